"""Scoring runs and foreign predictions with BLEU: the paper's table."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from choreo.baselines.cau.data import NIL, load_corpus
from choreo.baselines.cau.metrics import Metrics, bleu_scores, dance_metrics, without_waits
from choreo.baselines.cau.protocol import outcome
from choreo.baselines.cau.train import load_run
from choreo.dataset.choreography import latest
from choreo.dataset.music.pipeline import load_grid
from choreo.dataset.music.placement import nearest_beat
from choreo.dataset.store import Dataset, DatasetError
from choreo.dataset.timebase import music_frame_to_s


@dataclass
class ScoreRow:
    model: str
    runs: int
    dances: int
    bleu: dict[int, tuple[float, float]]  # n -> (mean, std over runs), with waits
    bleu_steps: dict[int, tuple[float, float]] = field(default_factory=dict)  # n -> (mean, std), steps only
    other: dict[str, tuple[float, float]] = field(default_factory=dict)  # choreographer metrics, (mean, std)
    notes: str = ""


def _mean_std(values: list[float]) -> tuple[float, float]:
    return float(np.mean(values)), float(np.std(values))


def evaluate_runs(
    ds: Dataset, runs: list[Path], method: str = "greedy", seed: int = 0, mode: str = "free"
) -> tuple[list[ScoreRow], str]:
    """Scores of every run on its own held-out tracks; runs of one model (folds) are averaged."""
    per_model: dict[str, list[tuple[Metrics, int]]] = {}
    sig = ""
    notes: dict[str, set[str]] = {}
    for path in runs:
        run = load_run(path)
        name = run.train_config.model
        if run.manifest_checksum != ds.manifest().checksum:
            notes.setdefault(name, set()).add("dataset changed since training")
        dances, music, skipped = load_corpus(ds, run.vocab, include=())  # references: approved dances by people
        test = [d for d in dances if d.has_music and d.track_id in set(run.split.test)]
        if not test:
            raise DatasetError(
                f"{path}: none of its held-out tracks {run.split.test} has a scorable dance in {ds.root}"
                + (f" ({skipped[0]})" if skipped else "")
            )
        try:
            met, sig = dance_metrics([outcome(run, d, music[d.track_id], mode, method, seed)[0] for d in test])
        except ValueError as exc:
            raise DatasetError(f"{path}: {exc}") from None
        per_model.setdefault(name, []).append((met, len(test)))
    rows = []
    for name, res in per_model.items():
        rows.append(
            ScoreRow(
                name,
                len(res),
                sum(r[1] for r in res),
                {n: _mean_std([r[0].bleu_waits[n] for r in res]) for n in range(1, 5)},
                {n: _mean_std([r[0].bleu_steps[n] for r in res]) for n in range(1, 5)},
                {
                    k: _mean_std([getattr(r[0], k) for r in res])
                    for k in ("start_error_beats", "length_ratio", "nonempty_share", "type_share")
                },
                "; ".join(sorted(notes.get(name, ()))),
            )
        )
    return rows, sig


def evaluate_predictions(ds: Dataset, directory: Path) -> tuple[list[ScoreRow], str]:
    """Score ChoreoNet-format JSON (arrays of dances with name, start_pos, movements) against ``ds``.

    Both sides get the NIL waits of their start (grid beats before start_pos) when
    the track has a beat grid, as generated sequences do; dances are matched by name.
    """
    d = Path(directory)
    if not d.exists():
        raise DatasetError(f"{directory}: no such file or folder of predictions")
    files = [d] if d.is_file() else sorted(d.rglob("*.json"))
    if not files:
        raise DatasetError(f"{directory}: no JSON files with predictions")
    t = ds.read_tables(["choreographies", "steps"])
    ch = latest(t["choreographies"]).set_index("name")
    hyps, refs, missing = [], [], []
    for f in files:
        try:
            data = json.loads(f.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DatasetError(f"{f}: not valid JSON ({exc})") from None
        for i, d in enumerate(data if isinstance(data, list) else [data]):
            if not isinstance(d, dict) or not isinstance(d.get("movements"), list) or "name" not in d:
                raise DatasetError(f"{f}: record {i} lacks 'name' or a 'movements' list")
            if d["name"] not in ch.index:
                missing.append(d["name"])
                continue
            r = ch.loc[d["name"]]
            st = t["steps"][
                (t["steps"]["choreography_id"] == r["choreography_id"]) & (t["steps"]["revision"] == r["revision"])
            ].sort_values("position")
            lead_ref = lead_hyp = 0
            try:
                _, grid = load_grid(ds, str(r["track_id"]))
                lead_ref = nearest_beat(grid.times_s, float(r["start_s"]))
                lead_hyp = nearest_beat(grid.times_s, music_frame_to_s(float(d.get("start_pos", 0))))
            except DatasetError:
                pass
            hyps.append([NIL] * lead_hyp + [str(m) for m in d["movements"]])
            refs.append([NIL] * lead_ref + [str(c) for c in st["cau"]])
    if not hyps:
        raise DatasetError(f"{directory}: no prediction names a dance of {ds.root} (e.g. {missing[:3]})")
    scores, sig = bleu_scores(hyps, refs)
    note = f"{len(missing)} predictions name no dance of the dataset" if missing else ""
    steps, _ = bleu_scores([without_waits(h) for h in hyps], [without_waits(r) for r in refs])
    return [
        ScoreRow(
            str(directory),
            1,
            len(hyps),
            {n: (v, 0.0) for n, v in scores.items()},
            {n: (v, 0.0) for n, v in steps.items()},
            notes=note,
        )
    ], sig


def format_table(rows: list[ScoreRow]) -> str:
    def cell(ms: tuple[float, float], runs: int) -> str:
        return f"{ms[0]:.3f}" + (f" ± {ms[1]:.3f}" if runs > 1 else "")

    lines = [
        "| model | runs | dances | BLEU-1..4 with waits | BLEU-1..4 steps only | start error [beats] | length ratio | "
        "with a CAU | CAUs of the type | notes |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        waits = " / ".join(cell(r.bleu[n], r.runs) for n in range(1, 5))
        steps = " / ".join(cell(r.bleu_steps[n], r.runs) for n in range(1, 5)) if r.bleu_steps else "-"
        other = [
            cell(r.other[k], r.runs) if k in r.other else "-"
            for k in ("start_error_beats", "length_ratio", "nonempty_share", "type_share")
        ]
        lines.append(
            f"| {r.model} | {r.runs} | {r.dances} | {waits} | {steps} | " + " | ".join(other) + f" | {r.notes} |"
        )
    return "\n".join(lines)
