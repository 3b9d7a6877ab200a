"""Retraining on new annotations: the same model and held-out tracks, the data as it is now, and a regression gate.

``retrain`` reuses a run's model, configs and held-out tracks, trains on the
dataset's dances as they are now (the training set chosen by
:func:`choreo.baselines.cau.data.training_revisions`), and compares the two runs on the
same held-out dances: the dataset's approved dances by people on those tracks.
The spread of a difference is the standard deviation of the BLEU-4 difference
over 200 paired bootstrap resamples of those dances (one run has no folds to
spread over); a change is called larger than the spread when it exceeds it. The
regression gate (:func:`gate`) decides on the paired bootstrap 95 % interval of the
difference instead, not on the bare difference.

Beside BLEU the comparison gives each run's next-CAU suggestions on the same held-out dances
(:mod:`choreo.baselines.cau.simulate`): hit rates @1 and @5 and the simulated choreographer's actions ratio (with
suggestions / the palette alone), both runs with the frozen fusion weights and the dataset's dances off the held-out
tracks as passages (what the annotator's strip would use with either run today), and the new - old differences with
paired percentile 95 % intervals over the dances (:data:`SUGGEST_BOOTSTRAP` resamples, seed 0).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from choreo.baselines.cau.data import Dance, build_vocabulary, load_corpus
from choreo.baselines.cau.metrics import DanceOutcome, bleu_scores, dance_metrics, without_waits
from choreo.baselines.cau.protocol import outcome
from choreo.baselines.cau.runfolder import run_files
from choreo.baselines.cau.train import Run, TrainConfig, load_run, train
from choreo.dataset.store import Dataset, DatasetError

GATE_KEY = "bleu4_steps"  # what the regression gate compares (span mode: the annotator's case)
BOOTSTRAP = 200
GATE_RESAMPLES = 1000  # the regression gate's paired bootstrap
SUGGEST_KEYS = ("hit_rate_1", "hit_rate_5", "actions_ratio")  # the suggestion figures compared
SUGGEST_BOOTSTRAP = 1000


@dataclass
class DataChange:
    """Dances of the training side since the old run: by name, with revisions."""

    added: list[str] = field(default_factory=list)
    revised: list[str] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)
    unchanged: int = 0

    def lines(self) -> list[str]:
        out = [
            f"training dances: {len(self.added)} added, {len(self.revised)} revised, {len(self.removed)} removed, "
            f"{self.unchanged} unchanged"
        ]
        for what, names in (("added", self.added), ("revised", self.revised), ("removed", self.removed)):
            if names:
                out.append(
                    f"  {what}: " + ", ".join(names[:12]) + (f" and {len(names) - 12} more" if len(names) > 12 else "")
                )
        return out


def data_change(old: list[dict], new: list[dict]) -> DataChange:
    o = {d["choreography_id"]: d for d in old}
    n = {d["choreography_id"]: d for d in new}
    ch = DataChange()
    for cid, d in sorted(n.items(), key=lambda kv: kv[1]["name"]):
        if cid not in o:
            ch.added.append(f"{d['name']} (rev {d['revision']})")
        elif int(o[cid]["revision"]) != int(d["revision"]):
            ch.revised.append(f"{d['name']} (rev {o[cid]['revision']} -> {d['revision']})")
        else:
            ch.unchanged += 1
    ch.removed = [
        f"{d['name']} (rev {d['revision']})"
        for cid, d in sorted(o.items(), key=lambda kv: kv[1]["name"])
        if cid not in n
    ]
    return ch


@dataclass
class Comparison:
    """Two runs on the same held-out dances."""

    dances: list[str]
    old: dict[str, dict[str, float]]  # mode -> metrics
    new: dict[str, dict[str, float]]
    spread: float  # bootstrap std of the new - old BLEU-4 steps only difference (span mode)
    signature: str = ""
    # "old"/"new": each run's span-mode outcomes on ``dances``, in order: the gate's paired bootstrap resamples them
    outcomes: dict[str, list[DanceOutcome]] = field(default_factory=dict)
    # "old"/"new": SUGGEST_KEYS -> value; "ci95": SUGGEST_KEYS -> [low, high] of new - old (empty: not computed)
    suggest: dict[str, dict] = field(default_factory=dict)

    def diff(self, mode: str, key: str) -> float:
        return self.new[mode][key] - self.old[mode][key]

    def lines(self, old_name: str, new_name: str) -> list[str]:
        keys = (
            "bleu4_steps",
            "bleu4_waits",
            "bleu1_steps",
            "start_error_beats",
            "length_ratio",
            "nonempty_share",
            "type_share",
        )
        out = [
            f"held-out dances ({len(self.dances)}): {', '.join(self.dances)}",
            f"| bounds | metric | {old_name} | {new_name} | difference |",
            "|---|---|---|---|---|",
        ]
        for mode in self.old:
            for k in keys:
                out.append(
                    f"| {mode} | {k} | {self.old[mode][k]:.3f} | {self.new[mode][k]:.3f} | {self.diff(mode, k):+.3f} |"
                )
        if self.suggest:
            for k in SUGGEST_KEYS:
                o, n, ci = self.suggest["old"][k], self.suggest["new"][k], self.suggest["ci95"][k]
                out.append(f"| suggest | {k} | {o:.3f} | {n:.3f} | {n - o:+.3f} [{ci[0]:+.3f}, {ci[1]:+.3f}] |")
        d = self.diff("span", GATE_KEY)
        out.append(
            f"BLEU-4 steps only (span) changed by {d:+.3f}; the bootstrap spread is {self.spread:.3f}: "
            + ("larger than the spread" if abs(d) > self.spread else "within the spread")
        )
        if self.signature:
            out.append(f"BLEU: sacrebleu {self.signature}")
        if self.suggest:
            out.append(
                "suggest: the strip's next-CAU suggestions on the same dances (hit rate @k: the expert's CAU among the "
                "first k; actions ratio: a simulated choreographer's actions with suggestions / the palette alone, "
                "lower is better), the frozen fusion weights, the dances off the held-out tracks as passages; "
                f"difference with a paired bootstrap 95 % interval over the dances ({SUGGEST_BOOTSTRAP} resamples)"
            )
        return out


def _outcomes(run: Run, dances: list[Dance], music, mode: str) -> list[DanceOutcome]:
    try:
        return [outcome(run, d, music[d.track_id], mode)[0] for d in dances]
    except ValueError as exc:
        raise DatasetError(str(exc)) from None


def paired_bootstrap_spread(
    old: list[DanceOutcome], new: list[DanceOutcome], n: int = BOOTSTRAP, seed: int = 0
) -> float:
    """Std of corpus BLEU-4 (steps only) new - old over resamples of the dances with replacement."""
    if len(old) < 2:
        return 0.0
    rng = np.random.default_rng(seed)
    diffs = []
    for _ in range(n):
        idx = rng.integers(0, len(old), len(old))
        refs = [without_waits(old[i].ref_with_waits) for i in idx]
        a = bleu_scores([without_waits(old[i].hyp_with_waits) for i in idx], refs)[0][4]
        b = bleu_scores([without_waits(new[i].hyp_with_waits) for i in idx], refs)[0][4]
        diffs.append(b - a)
    return float(np.std(diffs))


def compare(ds: Dataset, old: Run, new: Run, tracks: list[str]) -> Comparison:
    """Both runs on the dataset's approved dances by people of ``tracks``, over their expert span and free."""
    dances, music, _ = load_corpus(ds, build_vocabulary(ds), include=())
    test = [d for d in dances if d.has_music and d.track_id in set(tracks)]
    if not test:
        raise DatasetError(
            f"{ds.root}: none of the held-out tracks {tracks} has an approved dance with features to score on"
        )
    res: dict[str, dict[str, dict[str, float]]] = {"old": {}, "new": {}}
    kept: dict[str, list[DanceOutcome]] = {}
    sig = ""
    for mode in ("span", "free"):
        for name, run in (("old", old), ("new", new)):
            outs = _outcomes(run, test, music, mode)
            met, sig = dance_metrics(outs)
            res[name][mode] = met.row()
            if mode == "span":
                kept[name] = outs
    comparison = Comparison(
        [d.name for d in test],
        res["old"],
        res["new"],
        paired_bootstrap_spread(kept["old"], kept["new"]),
        sig,
        suggest=suggest_comparison(old, new, [d for d in dances if d.track_id not in set(tracks)], test, music),
    )
    comparison.outcomes = kept
    return comparison


def suggest_comparison(old: Run, new: Run, passages: list[Dance], test: list[Dance], music) -> dict[str, dict]:
    """Both runs' suggestion figures (:data:`SUGGEST_KEYS`) on ``test`` with ``passages``, and the new - old
    intervals (see the module docstring)."""
    from choreo.baselines.cau.simulate import evaluate, paired_difference, traces_of
    from choreo.baselines.cau.suggest import Suggester

    res = {
        name: evaluate([(Suggester.from_run(run, passages), test)], music, n_boot=1, control=False)
        for name, run in (("old", old), ("new", new))
    }
    d = paired_difference(traces_of(res["new"]), traces_of(res["old"]), SUGGEST_BOOTSTRAP, seed=0)["ci95"]

    def row(r: dict) -> dict[str, float]:
        return {"hit_rate_1": r["hit_rate"]["1"], "hit_rate_5": r["hit_rate"]["5"], "actions_ratio": r["actions_ratio"]}

    return {
        "old": row(res["old"]),
        "new": row(res["new"]),
        "ci95": {
            "hit_rate_1": d["hit_rate"]["1"],
            "hit_rate_5": d["hit_rate"]["5"],
            "actions_ratio": d["actions_ratio"],
        },
    }


def retrain(
    run_dir: Path, ds: Dataset, include: tuple[str, ...] | None = None, show_progress: bool = False
) -> tuple[Run, Run, DataChange]:
    """(old run, new run, what changed in its training data); the new run keeps the old one's configs and held-out
    tracks."""
    old = load_run(run_dir)
    tc = TrainConfig(**{**asdict(old.train_config), **({"include": tuple(include)} if include is not None else {})})
    new, _ = train(
        ds,
        tc,
        show_progress=show_progress,
        model_config=old.model_config if old.lm is not None or tc.model != "ngram" else None,
        keep_split=old.split,
    )
    return old, new, data_change(old.trained_on, new.trained_on)


def gate(comparison: Comparison, margin: float, n_resamples: int = GATE_RESAMPLES, seed: int = 0) -> tuple[bool, str]:
    """(passes, why): fails only on a significant regression, when the whole paired bootstrap 95 % interval of the
    new - reference difference of corpus BLEU-4 steps only (span mode, over the held-out dances) lies more than
    ``margin`` below 0. A drop beyond the margin whose interval still reaches above ``-margin`` is not called a
    regression: on these dances it cannot be told from chance (:func:`choreo.baselines.cau.metrics.paired_bootstrap`,
    ``n_resamples`` draws of the dances, numpy ``default_rng(seed)``)."""
    from choreo.baselines.cau.metrics import bleu_statistics, paired_bootstrap

    old, new = comparison.outcomes.get("old"), comparison.outcomes.get("new")
    if not old or not new or len(old) != len(new):
        raise ValueError("the gate needs both runs' outcomes on the same held-out dances (compare() keeps them)")

    def stats(outs: list[DanceOutcome]):
        return bleu_statistics(
            [without_waits(o.hyp_with_waits) for o in outs], [without_waits(o.ref_with_waits) for o in outs]
        )

    p = paired_bootstrap(stats(new), stats(old), n_resamples=n_resamples, seed=seed)
    lo, hi = p.diff_ci95
    ok = hi >= -margin
    return ok, (
        f"BLEU-4 steps only (span) {p.a:.3f} against the reference's {p.b:.3f}: {p.diff:+.3f}, 95 % interval "
        f"[{lo:+.3f}, {hi:+.3f}] (paired bootstrap over the {p.n_dances} held-out dances, {n_resamples} resamples, "
        f"seed {seed}): "
        + (
            f"a regression: the whole interval lies below -{margin:.3f}, the allowed margin"
            if not ok
            else f"no significant regression beyond the allowed margin of {margin:.3f}"
        )
    )


def find_runs(ds: Dataset, roots: list[Path]) -> list[tuple[Path, Run]]:
    """Runs under ``roots`` that were trained on this dataset (by its path), newest dataset revision first."""
    here = str(Path(ds.root).resolve())
    out = []
    for root in roots:
        for p in run_files(Path(root)):  # links followed, as every command follows them
            try:
                run = load_run(p.parent)
            except DatasetError:
                continue
            if run.dataset_path == here:
                out.append((p.parent, run))
    return sorted(out, key=lambda x: (-(x[1].dataset_revision or 0), str(x[0])))
