"""The evaluation protocol of CAU prediction: k-fold over tracks, every model, every way to bound a dance.

Folds are over the tracks with music, stratified by dance type and seeded
(:func:`choreo.baselines.cau.data.fold_assignment`); the assignment is saved. For each
fold every model trains on the other folds' dances (validation tracks for early
stopping come from those too; dances without music always train) and generates
each held-out dance three ways (see :class:`choreo.baselines.cau.generate.Bounds`):

* ``free``: the model chooses start and end, the paper's setting;
* ``span``: the expert's span is given (start and end beat), the annotator's case;
* ``steps``: the expert's number of steps, from the expert's start: the music-blind
  floor's setting, which compares grammars at equal length.

Scores per fold are corpus scores over the fold's held-out dances; the table
gives their mean and standard deviation over folds. Per dance type, the
held-out dances of all folds are pooled into one corpus (a type has too few
tracks for a score per fold). Nothing held out is used for training, early
stopping or any choice.

With ``suggest``, each fold's run also gives the strip's next-CAU suggestions on the fold's held-out dances
(:mod:`choreo.baselines.cau.simulate`: hit rates, a simulated choreographer's actions with suggestions and with the
palette alone, the music of another track of the type as a control), its fusion weights chosen on the fold's
training side alone (:func:`~choreo.baselines.cau.simulate.choose_weights_run`); figures per fold and pooled, with
paired bootstrap intervals over dances.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from choreo.baselines.cau.choreonet import ModelConfig
from choreo.baselines.cau.data import Dance, TrackMusic, build_vocabulary, fold_assignment, load_corpus
from choreo.baselines.cau.generate import Bounds, Generated, generate
from choreo.baselines.cau.metrics import DanceOutcome, Metrics, dance_metrics
from choreo.baselines.cau.train import MODEL_NAMES, Run, TrainConfig, load_run, save_run, split_corpus, train
from choreo.dataset.store import Dataset

MODES = ("free", "span", "steps")


def bounds_for(dance: Dance, mode: str) -> Bounds:
    if mode == "free":
        return Bounds()
    if mode == "span":
        return Bounds(start_beat=dance.start_beat, end_beat=int(dance.start_beat) + dance.total_beats)
    if mode == "steps":
        return Bounds(start_beat=dance.start_beat, n_steps=len(dance.caus))
    raise ValueError(f"unknown mode {mode!r}; use one of {MODES}")


def outcome(
    run: Run, dance: Dance, music: TrackMusic, mode: str, method: str = "greedy", seed: int = 0, no_repeat: int = 0
) -> tuple[DanceOutcome, Generated]:
    g = generate(
        run.model,
        run.vocab,
        music,
        dance.dance_type,
        method=method,
        bounds=bounds_for(dance, mode),
        seed=seed,
        no_repeat=no_repeat,
        **run.decoding(),
    )
    return DanceOutcome(
        dance.dance_type,
        g.with_waits(),
        dance.with_waits(),
        g.start_beat,
        int(dance.start_beat),
        g.total_beats,
        dance.total_beats,
        [run.vocab.dance_type.get(t) for t in g.tokens],
    ), g


@dataclass
class Variant:
    """One model setting in the protocol: a name, the model and its configs."""

    name: str
    train: TrainConfig
    model: ModelConfig | None = None
    # decoding alternatives scored on the same trained runs: name -> Run attributes to override (e.g. lm_weight 0),
    # and "method" for another decoding method than the protocol's
    alternatives: dict[str, dict] = field(default_factory=dict)


@dataclass
class FoldResult:
    variant: str
    fold: int
    mode: str
    metrics: dict[str, float]
    train_s: float
    best_epoch: int
    epochs: int


@dataclass
class Crossval:
    folds: dict[str, int]  # track -> fold
    results: list[FoldResult] = field(default_factory=list)
    per_type: dict[str, dict[str, dict[str, dict[str, float]]]] = field(
        default_factory=dict
    )  # variant -> mode -> type -> metrics
    outcomes: dict[str, dict[str, list[DanceOutcome]]] = field(
        default_factory=dict
    )  # variant -> mode -> all held-out dances
    signature: str = ""
    generate_s: dict[str, float] = field(
        default_factory=dict
    )  # variant -> mean generation time per dance (free mode) [s]
    suggest: dict[str, dict] = field(default_factory=dict)  # variant -> suggestion figures (suggestion_figures)

    def merge(self, other: "Crossval") -> "Crossval":
        self.results += other.results
        self.per_type.update(other.per_type)
        self.outcomes.update(other.outcomes)
        self.generate_s.update(other.generate_s)
        self.suggest.update(other.suggest)
        self.signature = other.signature or self.signature
        return self

    def summary(self, variant: str, mode: str, key: str) -> tuple[float, float]:
        v = [r.metrics[key] for r in self.results if r.variant == variant and r.mode == mode]
        return float(np.mean(v)), float(np.std(v))


def default_variants(models=MODEL_NAMES, seed: int = 0, epochs: int = 100, patience: int = 12) -> list[Variant]:
    return [Variant(m, TrainConfig(model=m, seed=seed, epochs=epochs, patience=patience)) for m in models]


def _reusable(path: Path, tc: TrainConfig, mc: ModelConfig | None = None) -> Run | None:
    """A run saved by an earlier protocol run with the same training and model settings, or None."""
    if not (path / "run.json").is_file():
        return None
    run = load_run(path)
    if asdict(run.train_config) != asdict(tc):
        return None
    if tc.model == "ngram":
        return run
    fixed = ("model", "vocab_size")  # set by training from the model's name and the dataset
    want = {k: v for k, v in asdict(mc or ModelConfig()).items() if k not in fixed}
    have = {k: v for k, v in asdict(run.model_config).items() if k not in fixed}
    return run if have == want else None


def _train_fold(ds: Dataset, corpus, model_config: ModelConfig | None, tc: TrainConfig) -> tuple[Run, list[Dance]]:
    return train(ds, tc, corpus=corpus, model_config=model_config)


# map_folds(fn, train_configs) -> (run, test dances) per config, in their order. The default trains each fold when the
# loop reaches it; baselines.cau.remote.fold_mapper trains them all at once on a cluster's workers.
MapFolds = Callable[
    [Callable[[TrainConfig], tuple[Run, list[Dance]]], list[TrainConfig]], Iterable[tuple[Run, list[Dance]]]
]


def crossval(
    ds: Dataset,
    variants: list[Variant],
    n_folds: int = 5,
    seed: int = 0,
    out: Path | None = None,
    method: str = "greedy",
    modes=MODES,
    log=print,
    reuse: bool = False,
    map_folds: MapFolds = map,
    train_missing: bool = True,
    suggest: bool = False,
) -> Crossval:
    """Run the protocol; with ``out``, write the fold assignment, every run and every generated dance there.

    ``reuse``: a fold whose run ``out`` already holds (same training settings) is loaded instead of
    trained again, and only generated and scored (e.g. after a change to decoding or scoring).
    ``map_folds``: how the folds' training runs (see MapFolds); generation, scoring and writing stay here.
    ``train_missing`` False (with ``reuse``): folds without a saved run are left out, not trained.
    ``suggest``: also the suggestion figures of every variant's runs (:func:`suggestion_figures`, seed ``seed``).
    """
    vocab = build_vocabulary(ds)
    corpus = load_corpus(ds, vocab, include=())
    dances, music, _ = corpus
    folds = fold_assignment({d.track_id: d.dance_type for d in dances if d.has_music}, n_folds, seed)
    res = Crossval(folds)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "folds.json").write_text(
            json.dumps({"n_folds": n_folds, "seed": seed, "track_fold": folds}, indent=1, sort_keys=True)
        )
    gen_time: dict[str, list[float]] = {}
    for v in variants:
        names = [v.name] + list(v.alternatives)
        for name in names:
            res.outcomes[name] = {m: [] for m in modes}
        configs = [
            TrainConfig(**{**asdict(v.train), "n_folds": n_folds, "fold": k, "seed": seed}) for k in range(n_folds)
        ]
        reused = [
            _reusable(out / v.name / f"fold{k}", tc, v.model) if reuse and out is not None else None
            for k, tc in enumerate(configs)
        ]
        missing = [tc for tc, r in zip(configs, reused) if r is None] if train_missing else []
        trained = iter(map_folds(partial(_train_fold, ds, corpus, v.model), missing))
        fold_runs: list[tuple[Run, list[Dance]]] = []
        for k in range(n_folds):
            run = reused[k]
            if run is None and not train_missing:
                continue
            if run is not None:
                test = [d for d in dances if d.has_music and d.track_id in set(run.split.test)]
            else:
                run, test = next(trained)
            assert not set(run.split.train + run.split.valid) & set(run.split.test)
            fold_runs.append((run, test))
            generated = []
            for name in names:
                overrides = dict(v.alternatives.get(name, {}))
                how = overrides.pop("method", method)
                saved = {a: getattr(run, a) for a in overrides}
                for a, val in overrides.items():
                    setattr(run, a, val)
                for mode in modes:
                    outs = []
                    for d in test:
                        t0 = time.perf_counter()
                        o, g = outcome(run, d, music[d.track_id], mode, how)
                        if mode == "free":
                            gen_time.setdefault(name, []).append(time.perf_counter() - t0)
                        outs.append(o)
                        generated.append(
                            {
                                "variant": name,
                                "dance": d.name,
                                "track": d.track_id,
                                "mode": mode,
                                "start_beat": g.start_beat,
                                "steps": g.tokens,
                                "n_beats": g.n_beats,
                                "ended_by": g.ended_by,
                            }
                        )
                    met, res.signature = dance_metrics(outs)
                    res.results.append(FoldResult(name, k, mode, met.row(), run.train_s, run.best_epoch, run.epochs))
                    res.outcomes[name][mode] += outs
                for a, val in saved.items():
                    setattr(run, a, val)
            if out is not None:
                save_run(run, out / v.name / f"fold{k}")
                (out / v.name / f"fold{k}" / "generated.json").write_text(json.dumps(generated, indent=1))
            r = [x for x in res.results if x.variant == v.name and x.fold == k]
            log(
                f"{v.name} fold {k} (lm weight {run.lm_weight:g}): "
                + ", ".join(
                    f"{x.mode} BLEU-4 steps {x.metrics['bleu4_steps']:.3f} waits {x.metrics['bleu4_waits']:.3f}"
                    for x in r
                )
                + f"; {run.train_s:.0f} s, best epoch {run.best_epoch}/{run.epochs}"
            )
        if suggest and fold_runs:
            res.suggest[v.name] = suggestion_figures(fold_runs, dances, music, seed=seed)
            res.suggest[v.name].pop("traces")
            res.suggest[v.name].pop("shuffled_traces")
            log(f"{v.name} suggestions: " + suggestion_line(res.suggest[v.name]))
        for name in names:
            res.per_type[name] = {}
            for mode in modes:
                res.per_type[name][mode] = {}
                for dt in sorted({o.dance_type for o in res.outcomes[name][mode]}):
                    met, _ = dance_metrics([o for o in res.outcomes[name][mode] if o.dance_type == dt])
                    res.per_type[name][mode][dt] = met.row()
    res.generate_s = {k: float(np.mean(x)) for k, x in gen_time.items()}
    if out is not None:
        (out / "results.json").write_text(
            json.dumps(
                {
                    "folds": folds,
                    "results": [asdict(r) for r in res.results],
                    "per_type": res.per_type,
                    "signature": res.signature,
                    "generate_s": res.generate_s,
                    **({"suggest": res.suggest} if suggest else {}),
                },
                indent=1,
            )
        )
    return res


def pooled(outcomes: list[DanceOutcome]) -> Metrics:
    return dance_metrics(outcomes)[0]


def suggestion_figures(
    folds: list[tuple[Run, list[Dance]]],
    dances: list[Dance],
    music: dict[str, TrackMusic],
    seed: int = 0,
    n_boot: int = 1000,
    select: bool = True,
    log=None,
) -> dict:
    """The suggestions of each fold's run on its held-out dances (``folds``: run and test dances, as the protocol
    makes them; ``dances``: the corpus, whose split by each run's tracks gives the passages and the dances the
    fusion weights are chosen on). :func:`choreo.baselines.cau.simulate.evaluate` over all folds: pooled and per
    type, with ``by_fold`` (one entry per fold) and ``settings.weight_choice``; the traces are kept for paired
    comparisons (:func:`choreo.baselines.cau.simulate.paired_difference`)."""
    from choreo.baselines.cau.simulate import choose_weights_run, evaluate
    from choreo.baselines.cau.suggest import FusionWeights, Suggester

    jobs, how = [], []
    for run, test in folds:
        part = split_corpus(dances, run.split)
        weights, chosen = FusionWeights(), {"chosen": asdict(FusionWeights()), "on": "the frozen defaults"}
        if select:
            weights, chosen = choose_weights_run(run, part["train"], part["valid"], music)
        jobs.append((Suggester.from_run(run, part["train"] + part["valid"], weights), test))
        how.append({"fold": run.split.fold, **chosen})
    res = evaluate(jobs, music, seed=seed, n_boot=n_boot, log=log)
    res["by_fold"] = [
        {"fold": how[f["job"]]["fold"], **{k: v for k, v in f.items() if k != "job"}} for f in res.pop("by_job")
    ]
    res["settings"]["weight_choice"] = how
    return res


def suggestion_line(res: dict) -> str:
    """One line of suggestion figures: hit rates, actions per step both ways, the ratio, another track's ratio."""
    hr = res["hit_rate"]
    return (
        f"hit @1 {hr['1']:.3f} @3 {hr['3']:.3f} @5 {hr['5']:.3f} @9 {hr['9']:.3f}; actions per step "
        f"{res['actions_per_step']['suggest']:.2f} (palette alone {res['actions_per_step']['palette']:.2f}), "
        f"ratio {res['actions_ratio']:.3f} (another track's music {res['shuffled_music']['actions_ratio']:.3f})"
    )
