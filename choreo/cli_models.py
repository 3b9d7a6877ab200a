"""``choreo train cau``, ``choreo evaluate cau`` and ``choreo predict``: the CAU prediction models."""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

from choreo.dataset.records import DANCE_TYPES
from choreo.dataset.store import DatasetError

if TYPE_CHECKING:  # the models import torch: only the commands that run one do
    from choreo.baselines.cau.predict import Prediction

# baselines.cau.generate.DECODING_METHODS, named here so that building the parser does not import torch
# (tests/baselines/test_cau.py checks that the two agree)
DECODING_METHODS = ("greedy", "sample", "beam", "mbr")
DEFAULT_METHOD = "mbr"  # the generation commands' default (baselines.cau.generate.DEFAULT_METHOD)


def _start_s(p: Prediction) -> float:
    """When the prediction's first step starts [s]."""
    if p.music is None:  # predict_file and predict_many return the music they read
        raise RuntimeError("the prediction came back without its music")
    return p.music.beat_time(p.start_beat)


def _positive_or_zero(v: str) -> int:
    """An argparse type: a whole number >= 0 (argparse reports anything else and exits 2)."""
    try:
        n = int(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {v!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"expected 0 or more, got {n}")
    return n


def _positive(v: str) -> int:
    """An argparse type: a whole number >= 1."""
    n = _positive_or_zero(v)
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected 1 or more, got {n}")
    return n


def _warn_include(include: list[str]) -> None:
    for what, why in (("drafts", "unreviewed drafts"), ("model", "dances a model wrote")):
        if what in include:
            print(f"warning: --include {what}: {why} become training targets", file=sys.stderr)


def _best_epochs(history: list[dict]) -> str:
    """'best validation loss L at epoch E of N', per member for an ensemble."""
    parts = []
    members = sorted({h.get("member", 0) for h in history})
    for k in members:
        hist = [h for h in history if h.get("member", 0) == k]
        scored = [h for h in hist if h["valid_loss"] is not None]
        best = min(scored, key=lambda h: h["valid_loss"]) if scored else hist[0]
        vl = f"{best['valid_loss']:.3f}" if best["valid_loss"] is not None else "n/a"
        tag = f"member {k} (seed offset {k}): " if len(members) > 1 else ""
        parts.append(f"{tag}best validation loss {vl} at epoch {best['epoch']} of {len(hist)}")
    return ("ensemble of %d networks; " % len(members) if len(members) > 1 else "") + "; ".join(parts)


def cmd_train(a: argparse.Namespace) -> int:
    from choreo.baselines.cau.choreonet import ModelConfig
    from choreo.baselines.cau.train import TrainConfig, check_run_destination, save_run, train
    from choreo.dataset.store import Dataset

    check_run_destination(Path(a.output))  # before the training, not after it
    _warn_include(a.include)
    cfg = TrainConfig(
        model=a.model,
        epochs=a.epochs,
        patience=a.patience,
        seed=a.seed,
        n_test=a.heldout,
        n_folds=a.folds,
        fold=a.fold,
        include=tuple(a.include),
    )
    if a.members < 1 or (a.members > 1 and a.model == "ngram"):
        why = "an ensemble is of neural models (the n-gram has no seed)" if a.members > 1 else "at least 1"
        print(f"error: --members {a.members}: {why}; nothing written", file=sys.stderr)
        return 2
    run, test = train(
        Dataset.open(a.ds),
        cfg,
        show_progress=sys.stderr.isatty(),
        model_config=ModelConfig(members=a.members) if a.model != "ngram" else None,
    )
    save_run(run, Path(a.output))
    print(
        f"{a.model}: {_best_epochs(run.history)}, {run.train_s:.1f} s; "
        f"train {len(run.split.train)} / valid {len(run.split.valid)} / test {len(run.split.test)} tracks (test: "
        f"{', '.join(run.split.test)})"
    )
    print(
        f"trained on {len(run.trained_on)} dances of dataset revision {run.dataset_revision} (approved by people"
        + (f", plus {', '.join(a.include)}" if a.include else "")
        + "); the list is in run.json"
    )
    print(f"run written to {a.output} ({', '.join(sorted(p.name for p in Path(a.output).iterdir()))})")
    return 0


def cmd_retrain(a: argparse.Namespace) -> int:
    from choreo.baselines.cau.retrain import compare, gate, retrain
    from choreo.baselines.cau.runfolder import check_retrain_input
    from choreo.baselines.cau.train import check_run_destination, load_run, save_run
    from choreo.dataset.store import Dataset

    check_run_destination(Path(a.output))
    if a.fail_below:  # the reference run checked before anything is trained or written
        load_run(Path(a.fail_below))
    if a.include is not None:
        _warn_include(a.include)
    ds = Dataset.open(a.ds)
    check_retrain_input(ds, Path(a.run))  # the input run whole, before anything is trained or written
    old, new, change = retrain(
        Path(a.run), ds, tuple(a.include) if a.include is not None else None, show_progress=sys.stderr.isatty()
    )
    save_run(new, Path(a.output))
    print(
        f"retrained {new.train_config.model} on dataset revision {new.dataset_revision} (the old run: revision "
        f"{old.dataset_revision}); "
        f"held out: {', '.join(new.split.test)}"
    )
    print("\n".join(change.lines()))
    cmp = compare(ds, old, new, new.split.test)
    print("\n".join(cmp.lines(str(a.run), str(a.output))))
    print(f"new run written to {a.output}")
    if a.fail_below:
        ref = old if Path(a.fail_below).resolve() == Path(a.run).resolve() else load_run(Path(a.fail_below))
        gcmp = cmp if ref is old else compare(ds, ref, new, new.split.test)
        ok, why = gate(gcmp, a.margin)
        print(f"regression gate: {'passed' if ok else 'FAILED'}: {why}")
        if not ok:
            return 1
    return 0


def cmd_runs(a: argparse.Namespace) -> int:
    from choreo.baselines.cau.runfolder import survey
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    found = survey(ds, [Path(p) for p in a.search])  # the runs of ds, then every run folder that cannot be read
    runs = [(f.path, f.run) for f in found if f.problem is None]
    broken = [  # each problem names its file; the folder is added where it does not
        f.problem if f.problem.startswith(str(f.path)) else f"{f.path}: {f.problem}"
        for f in found
        if f.problem is not None
    ]
    man = ds.manifest()
    if a.format == "json":
        print(
            json.dumps(
                [
                    {
                        "run": str(path),
                        "model": run.train_config.model,
                        "dataset_revision": run.dataset_revision,
                        "current": run.manifest_checksum == man.checksum,
                        "dances": len(run.trained_on),
                        "heldout_tracks": run.split.test,
                        "scores": run.scores,
                    }
                    for path, run in runs
                ]
                + [{"run": str(f.path), "broken": f.problem} for f in found if f.problem is not None],
                indent=1,
            )
        )
        return 0
    if not runs:
        print(f"no run under {', '.join(a.search)} was trained on {ds.root}")
        print("".join(f"broken: {b}\n" for b in broken), end="")
        return 0
    print("| run | model | dataset revision | dances | held-out tracks | BLEU-4 steps (span) | BLEU-4 waits (span) |")
    print("|---|---|---|---|---|---|---|")
    for path, run in runs:
        rev = f"{run.dataset_revision}" + (" (current)" if run.manifest_checksum == man.checksum else "")
        sc = run.scores
        cells = [f"{sc['bleu4_steps']:.3f}", f"{sc['bleu4_waits']:.3f}"] if sc else ["-", "-"]
        print(
            f"| {path} | {run.train_config.model} | {rev} | {len(run.trained_on)} | {', '.join(run.split.test)} | "
            + " | ".join(cells)
            + " |"
        )
    print("".join(f"broken: {b}\n" for b in broken), end="")
    print(f"dataset {ds.root} is at revision {man.revision}")
    return 0


def cmd_crossval(a: argparse.Namespace) -> int:
    from choreo.baselines.cau.protocol import crossval, default_variants, suggestion_line
    from choreo.baselines.cau.report import crossval_table
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    variants = default_variants(a.models, a.seed, a.epochs, a.patience)
    opts = dict(
        n_folds=a.folds,
        seed=a.seed,
        out=Path(a.output),
        method=a.method,
        log=lambda m: print(m, file=sys.stderr, flush=True),
        suggest=a.suggest,
    )
    if a.cluster:
        from choreo.baselines.cau.remote import fold_mapper
        from choreo.dataset.cluster import Cluster

        with Cluster(a.cluster) as cluster:  # the folds train on the workers; generation, scores and files stay here
            print(cluster.banner("train the folds"), file=sys.stderr)
            res = crossval(ds, variants, map_folds=fold_mapper(cluster), **opts)
    else:
        res = crossval(ds, variants, **opts)
    if a.format == "json":
        rows = [{"model": r.variant, "fold": r.fold, "bounds": r.mode, **r.metrics} for r in res.results]
        print(
            json.dumps(
                {
                    "signature": res.signature,
                    "folds": res.folds,
                    "results": rows,
                    "per_type": res.per_type,
                    **({"suggest": res.suggest} if a.suggest else {}),
                },
                indent=1,
            )
        )
        return 0
    print(crossval_table(res, [v.name for v in variants]))
    for name, sug in res.suggest.items():
        print(f"{name} suggestions (held-out dances of every fold): {suggestion_line(sug)}")
    print(f"folds, runs, generated dances and results.json written to {a.output}")
    return 0


def cmd_evaluate(a: argparse.Namespace) -> int:
    from choreo.baselines.cau.score import evaluate_predictions, evaluate_runs, format_table
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    if a.predictions:
        rows, sig = evaluate_predictions(ds, Path(a.predictions))
    else:
        if not a.runs:
            raise DatasetError("give one or more RUN directories, or --predictions DIR")
        rows, sig = evaluate_runs(ds, [Path(r) for r in a.runs], method=a.method, seed=a.seed, mode=a.mode)
    if a.format == "json":
        print(
            json.dumps(
                {
                    "signature": sig,
                    "bounds": None if a.predictions else a.mode,
                    "method": None if a.predictions else a.method,
                    "rows": [asdict(r) for r in rows],
                },
                indent=1,
            )
        )
        return 0
    print(format_table(rows))
    print(
        f"BLEU: sacrebleu corpus BLEU-n, {sig}; SOD/EOD excluded; with waits: a NIL per grid beat before the start, "
        "steps only: NILs removed; "
        f"generation: {a.method + ', ' + a.mode if not a.predictions else 'given'}"
    )
    return 0


def cmd_evaluate_on(a: argparse.Namespace) -> int:
    """``choreo evaluate cau RUN --on DS``: every protocol, the music controls and the floor, with intervals."""
    from choreo.baselines.cau.evaluation import evaluate_on, format_text
    from choreo.dataset.store import Dataset

    if a.predictions or len(a.items) != 1:
        raise DatasetError("--on DS scores one run: give one RUN directory (and no --predictions)")
    if not Path(a.items[0], "run.json").is_file():
        raise DatasetError(f"{a.items[0]}: not a run directory (no run.json)")
    res = evaluate_on(Path(a.items[0]), Dataset.open(a.on), method=a.method, seed=a.seed, n_resamples=a.resamples)
    print(json.dumps(res, indent=1) if a.format == "json" else format_text(res))
    return 0


def cmd_evaluate_suggest(a: argparse.Namespace) -> int:
    from choreo.baselines.cau.simulate import evaluate, format_text, jobs_for_ngram_folds, jobs_for_run
    from choreo.baselines.cau.train import load_run
    from choreo.dataset.store import Dataset

    if a.ngram == bool(a.run):
        raise DatasetError("give a RUN directory, or --ngram with --on DS")
    if a.ngram:
        if not a.on:
            raise DatasetError("--ngram builds the grammar from a dataset's dances: give it with --on DS")
        jobs, music, chosen = jobs_for_ngram_folds(Dataset.open(a.on), a.folds, a.seed, select=not a.default_weights)
    else:
        run = load_run(Path(a.run))
        ds = Dataset.open(a.on or run.dataset_path)
        jobs, music, chosen = jobs_for_run(run, ds, on_other=bool(a.on), select=not a.default_weights)
    res = evaluate(jobs, music, seed=a.seed)
    res["settings"]["weight_choice"] = chosen or "the frozen defaults (suggest.FusionWeights)"
    if a.ngram:
        res["settings"]["folds"] = {"n_folds": a.folds, "seed": a.seed, "over": "every track with a dance"}
    if a.format == "json":
        traces = ("traces", "shuffled_traces")
        print(json.dumps({k: v for k, v in res.items() if k not in traces or a.traces}, indent=1))
        return 0
    print(format_text(res))
    return 0


def cmd_predict(a: argparse.Namespace) -> int:
    from choreo.baselines.cau.predict import predict_file

    if len(a.music) > 1 or a.cluster or Path(a.music[0]).is_dir():
        return _predict_batch(a)
    t = time.perf_counter()
    res = predict_file(
        Path(a.run),
        Path(a.music[0]),
        a.dance_type,
        method=a.method,
        seed=a.seed,
        temperature=a.temperature,
        into=Path(a.into) if a.into else None,
        start_s=a.start_s,
        end_s=a.end_s,
        no_repeat=a.no_repeat,
    )
    print(f"starts on grid beat {res.start_beat} at {_start_s(res):.2f} s")
    for tok, b, n, ts in res.steps:
        print(f"{b:5d}  {ts:8.2f} s  {n:3d} beats  {tok}")
    print(
        f"{len(res.steps)} steps ({res.ended_by}); features {res.features_s:.1f} s, generation "
        f"{res.generate_s * 1000:.0f} ms; total {time.perf_counter() - t:.1f} s"
    )
    print(f"settings: {res.settings}")
    if res.choreography_id:
        print(
            f"written to {a.into} as draft {res.choreography_id} of track {res.track_id}; open it in the annotator to "
            "correct it"
        )
    return 0


def _predict_batch(a: argparse.Namespace) -> int:
    """Many files (a folder, a list, or any with --cluster): a line per file, failures with their worker, exit 1 if any
    failed."""
    import json

    from choreo.baselines.cau.batch import music_files, predict_many
    from choreo.dataset.store import atomic_write_bytes, check_output_path

    if a.cluster and a.into:  # refused before a cluster starts
        raise DatasetError(
            "--into writes to a dataset, which only this process does, not the cluster's workers: add the music with "
            "'choreo track-add' and 'choreo features --cluster', or predict --into without --cluster"
        )
    if a.output:  # before the predictions, not after them
        check_output_path(Path(a.output))
    files = music_files(a.music)
    opts = dict(
        method=a.method,
        seed=a.seed,
        temperature=a.temperature,
        into=Path(a.into) if a.into else None,
        start_s=a.start_s,
        end_s=a.end_s,
        no_repeat=a.no_repeat,
        show_progress=sys.stderr.isatty(),
    )
    t = time.perf_counter()
    if a.cluster:
        from choreo.dataset.cluster import Cluster

        with Cluster(a.cluster) as cluster:
            print(cluster.banner(f"predict {len(files)} files"), file=sys.stderr)
            outcomes = predict_many(Path(a.run), files, a.dance_type, cluster=cluster, **opts)
    else:
        outcomes = predict_many(Path(a.run), files, a.dance_type, **opts)
    for o in outcomes:
        p = o.prediction
        if p is not None:  # o.ok
            print(
                f"{o.music}: {len(p.steps)} steps ({p.ended_by}) from grid beat {p.start_beat} at "
                f"{_start_s(p):.2f} s: "
                + " ".join(tok for tok, _, _, _ in p.steps)
                + (f"; draft {p.choreography_id} of track {p.track_id}" if p.choreography_id else "")
            )
        else:
            print(f"{o.music}: FAILED " + (f"on worker {o.worker}: " if o.worker else "") + o.error)
    failed = [o for o in outcomes if not o.ok]
    if any(o.ok for o in outcomes):
        print(f"settings: {next(o.prediction.settings for o in outcomes if o.prediction is not None)}")
    print(f"{len(outcomes) - len(failed)} files predicted, {len(failed)} failed; {time.perf_counter() - t:.1f} s")
    if a.output:
        rows = [
            {"music": o.music, "worker": o.worker, "error": o.error}
            | (
                {
                    "start_beat": o.prediction.start_beat,
                    "ended_by": o.prediction.ended_by,
                    "settings": o.prediction.settings,
                    "steps": [
                        {"cau": tok, "beat": b, "n_beats": n, "time_s": ts} for tok, b, n, ts in o.prediction.steps
                    ],
                }
                if o.prediction is not None  # o.ok
                else {}
            )
            for o in outcomes
        ]
        atomic_write_bytes(Path(a.output), json.dumps(rows, indent=1).encode())
        print(f"predictions written to {a.output}")
    return 1 if failed else 0


def register(sub) -> None:
    s = sub.add_parser("train", help="train a model on a dataset")
    tsub = s.add_subparsers(dest="what", required=True)
    s = tsub.add_parser("cau", help="train a CAU prediction model")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("--model", required=True, choices=("choreonet", "nonrecurrent", "onetoone", "ngram"))
    s.add_argument("-o", "--output", required=True, help="run directory")
    s.add_argument("--epochs", type=_positive, default=100)
    s.add_argument(
        "--patience", type=int, default=12, help="stop after this many epochs without a better validation loss"
    )
    s.add_argument("--seed", type=int, default=0)
    s.add_argument(
        "--members",
        type=int,
        default=1,
        help="train this many networks from seeds SEED, SEED+1, ... and decode with the mean of their probabilities",
    )
    s.add_argument("--heldout", type=int, default=5, help="held-out test tracks (chosen by the seed)")
    s.add_argument("--folds", type=int, help="k-fold over tracks instead of --heldout")
    s.add_argument("--fold", type=int, default=0)
    s.add_argument(
        "--include",
        nargs="+",
        default=[],
        choices=("submitted", "drafts", "model"),
        help="train also on these besides dances approved by people (drafts and model output are warned about)",
    )
    s.set_defaults(func=cmd_train)

    s = sub.add_parser(
        "retrain", help="retrain a run on the dataset as it is now, compare with it, and gate regressions"
    )
    s.add_argument("run", help="the run to retrain: its model, configs and held-out tracks are reused")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("-o", "--output", required=True, help="the new run directory")
    s.add_argument(
        "--include", nargs="+", choices=("submitted", "drafts", "model"), help="default: what the old run included"
    )
    s.add_argument(
        "--fail-below",
        metavar="RUN",
        help="exit 1 when the new run scores below RUN by more than --margin (BLEU-4 steps only, span)",
    )
    s.add_argument("--margin", type=float, default=0.02)
    s.set_defaults(func=cmd_retrain)

    s = sub.add_parser("runs", help="list the runs trained on a dataset, with their held-out scores")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument(
        "--search", nargs="+", default=["."], help="directories searched for runs (default: the current one)"
    )
    s.add_argument("--format", choices=("text", "json"), default="text")
    s.set_defaults(func=cmd_runs)

    s = sub.add_parser("evaluate", help="score models")
    esub = s.add_subparsers(dest="what", required=True)
    s = esub.add_parser("cau", help="BLEU-1..4 of CAU sequences on the runs' held-out tracks")
    s.add_argument("items", nargs="+", metavar="RUN... DS", help="run directories, then the dataset")
    s.add_argument("--predictions", help="score ChoreoNet-format JSON predictions in this directory instead of runs")
    s.add_argument("--format", choices=("text", "json"), default="text")
    s.add_argument("--method", choices=DECODING_METHODS, default="greedy")
    s.add_argument(
        "--mode",
        choices=("free", "span", "steps"),
        default="free",
        help="free: the model chooses start and end; span: the expert's span is given; steps: the expert's number of "
        "steps",
    )
    s.add_argument("--seed", type=int, default=0)
    s.add_argument(
        "--on",
        metavar="DS",
        help="score one RUN on every dance of DS held out for it: every protocol (free, span, steps, "
        "teacher_forced), the music controls and the run's n-gram, with paired bootstrap intervals",
    )
    s.add_argument("--resamples", type=_positive, default=1000, help="--on: bootstrap resamples (seeded by --seed)")
    s.set_defaults(
        func=lambda a: (
            cmd_evaluate_on(a)
            if a.on
            else cmd_evaluate(argparse.Namespace(**{**vars(a), "runs": a.items[:-1], "ds": a.items[-1]}))
        )
    )

    s = esub.add_parser(
        "suggest", help="next-CAU suggestions: a simulated choreographer rebuilds held-out dances, actions counted"
    )
    s.add_argument("run", nargs="?", help="a trained run: its held-out tracks' dances (or every dance of --on DS)")
    s.add_argument("--ngram", action="store_true", help="the n-gram alone, k-fold over the tracks of --on DS")
    s.add_argument("--on", metavar="DS", help="the dataset (default: the run's)")
    s.add_argument("--folds", type=_positive, default=5, help="--ngram: folds over the tracks")
    s.add_argument("--seed", type=int, default=0, help="folds, the other track's music, the bootstrap")
    s.add_argument("--format", choices=("text", "json"), default="text")
    s.add_argument("--traces", action="store_true", help="json: also every dance's ranks and actions")
    s.add_argument(
        "--default-weights",
        action="store_true",
        help="use the frozen fusion weights instead of choosing them per fold (on the training dances alone)",
    )
    s.set_defaults(func=cmd_evaluate_suggest)

    s = sub.add_parser("predict", help="generate a CAU sequence for a music file")
    s.add_argument("run", help="a CAU run directory ('choreo train cau')")
    s.add_argument(
        "music",
        nargs="+",
        help="a music file; or several, folders of them, fsspec URLs (with --cluster): one line each",
    )
    s.add_argument("--dance-type", required=True, choices=tuple(DANCE_TYPES))
    s.add_argument(
        "--method",
        choices=DECODING_METHODS,
        default=DEFAULT_METHOD,
        help="mbr (default): the dance most like the others among the greedy one and 64 sampled at --temperature; "
        "greedy: the most likely step each time",
    )
    s.add_argument("--temperature", type=float, default=1.0)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument(
        "--no-repeat",
        type=_positive_or_zero,
        default=0,
        metavar="K",
        help="never repeat a K-gram of steps (e.g. 2 or 3 stops a dance circling in one chain of figures); 0: off",
    )
    s.add_argument(
        "--start-s",
        type=float,
        help="the dance starts here [s] (snapped to the nearest beat); default: the model chooses",
    )
    s.add_argument("--end-s", type=float, help="the dance fills the music up to here [s]; default: the model ends it")
    s.add_argument("--into", help="also write it as a draft choreography into this dataset")
    s.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="predict the files on a Dask cluster: a scheduler address (tcp://HOST:8786) or local:N; "
        "the workers read RUN at its path and the music by path or URL",
    )
    s.add_argument("-o", "--output", help="many files: also write the predictions to this JSON file")
    s.set_defaults(func=cmd_predict)

    s = sub.add_parser("crossval", help="the evaluation protocol: k-fold over tracks, every model")
    csub = s.add_subparsers(dest="what", required=True)
    s = csub.add_parser(
        "cau", help="k-fold cross-validation of CAU prediction models (BLEU with waits and steps only, start, length)"
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument(
        "-o",
        "--output",
        required=True,
        help="directory for the fold assignment, runs, generated dances and results.json",
    )
    s.add_argument(
        "--models",
        nargs="+",
        default=["choreonet", "nonrecurrent", "onetoone", "ngram"],
        choices=("choreonet", "nonrecurrent", "onetoone", "ngram"),
    )
    s.add_argument("--folds", type=int, default=5)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--epochs", type=_positive, default=100)
    s.add_argument("--patience", type=int, default=12)
    s.add_argument("--method", choices=DECODING_METHODS, default="greedy")
    s.add_argument(
        "--format", choices=("text", "json"), default="text", help="json: every fold's scores and the per-type scores"
    )
    s.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="train the folds on a Dask cluster: a scheduler address (tcp://HOST:8786) or local:N; "
        "the workers read the dataset at its path (a shared filesystem)",
    )
    s.add_argument(
        "--suggest",
        action="store_true",
        help="also the next-CAU suggestions of every fold's run on its held-out dances (hit rates, simulated actions, "
        "another track's music), into results.json",
    )
    s.set_defaults(func=cmd_crossval)
