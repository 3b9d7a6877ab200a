"""Scoring runs and foreign predictions with BLEU: the paper's table."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from baselines.cau.data import NIL, dance_examples
from baselines.cau.evaluate import bleu_scores
from baselines.cau.generate import generate
from baselines.cau.train import load_run
from dataset.choreography import latest
from dataset.music.align import align_dance
from dataset.music.pipeline import load_grid
from dataset.store import Dataset, DatasetError


@dataclass
class ScoreRow:
    model: str
    runs: int
    dances: int
    bleu: dict[int, tuple[float, float]]  # n -> (mean, std over runs)
    notes: str = ""


def evaluate_runs(ds: Dataset, runs: list[Path], method: str = "greedy", seed: int = 0) -> tuple[list[ScoreRow], str]:
    """BLEU of every run on its own held-out tracks; runs of one model (folds) are averaged."""
    per_model: dict[str, list[tuple[dict[int, float], int]]] = {}
    sig = ""
    notes: dict[str, set[str]] = {}
    for path in runs:
        run = load_run(path)
        name = run.train_config.model
        if run.manifest_checksum != ds.manifest().checksum:
            notes.setdefault(name, set()).add("dataset changed since training")
        examples, music, skipped = dance_examples(ds, run.vocab, with_windows=False)
        test = [e for e in examples if e.track_id in set(run.split.test)]
        if not test:
            raise DatasetError(f"{path}: none of its held-out tracks {run.split.test} has a scorable dance in {ds.root}" + (f" ({skipped[0]})" if skipped else ""))
        hyps = [generate(run.model, run.vocab, music[e.track_id], e.dance_type, method=method, seed=seed).tokens for e in test]
        scores, sig = bleu_scores(hyps, [e.references() for e in test])
        per_model.setdefault(name, []).append((scores, len(test)))
    rows = []
    for name, res in per_model.items():
        bleu = {n: (float(np.mean([r[0][n] for r in res])), float(np.std([r[0][n] for r in res]))) for n in range(1, 5)}
        rows.append(ScoreRow(name, len(res), sum(r[1] for r in res), bleu, "; ".join(sorted(notes.get(name, ())))))
    return rows, sig


def evaluate_predictions(ds: Dataset, directory: Path) -> tuple[list[ScoreRow], str]:
    """Score ChoreoNet-format JSON (arrays of dances with name, start_pos, movements) against ``ds``.

    Both sides get the NIL waits of their start (grid beats before start_pos) when
    the track has a beat grid, as generated sequences do; dances are matched by name.
    """
    files = sorted(Path(directory).rglob("*.json"))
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
            st = t["steps"][(t["steps"]["choreography_id"] == r["choreography_id"]) & (t["steps"]["revision"] == r["revision"])].sort_values("position")
            lead_ref = lead_hyp = 0
            try:
                _, grid = load_grid(ds, str(r["track_id"]))
                lead_ref = align_dance(float(r["start_s"]), None, 1, grid.times_s).nearest_beat
                lead_hyp = align_dance(float(d.get("start_pos", 0)) / 25.0, None, 1, grid.times_s).nearest_beat
            except DatasetError:
                pass
            hyps.append([NIL] * lead_hyp + [str(m) for m in d["movements"]])
            refs.append([NIL] * lead_ref + [str(c) for c in st["cau"]])
    if not hyps:
        raise DatasetError(f"{directory}: no prediction names a dance of {ds.root} (e.g. {missing[:3]})")
    scores, sig = bleu_scores(hyps, refs)
    note = f"{len(missing)} predictions name no dance of the dataset" if missing else ""
    return [ScoreRow(str(directory), 1, len(hyps), {n: (v, 0.0) for n, v in scores.items()}, note)], sig


def format_table(rows: list[ScoreRow]) -> str:
    lines = ["| model | runs | dances | BLEU-1 | BLEU-2 | BLEU-3 | BLEU-4 | notes |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cells = [f"{m:.3f}" + (f" ± {s:.3f}" if r.runs > 1 else "") for m, s in (r.bleu[n] for n in range(1, 5))]
        lines.append(f"| {r.model} | {r.runs} | {r.dances} | " + " | ".join(cells) + f" | {r.notes} |")
    return "\n".join(lines)
