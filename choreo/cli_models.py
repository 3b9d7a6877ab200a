"""``choreo train cau``, ``choreo evaluate cau`` and ``choreo predict``: the CAU prediction models."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from dataset.store import DatasetError


def _warn_include(include: list[str]) -> None:
    for what, why in (("drafts", "unreviewed drafts"), ("model", "dances a model wrote")):
        if what in include:
            print(f"warning: --include {what}: {why} become training targets", file=sys.stderr)


def cmd_train(a: argparse.Namespace) -> int:
    from baselines.cau.train import TrainConfig, save_run, train
    from dataset.store import Dataset

    _warn_include(a.include)
    cfg = TrainConfig(model=a.model, epochs=a.epochs, patience=a.patience, seed=a.seed, n_test=a.heldout, n_folds=a.folds, fold=a.fold,
                      include=tuple(a.include))
    run, test = train(Dataset.open(a.ds), cfg, show_progress=sys.stderr.isatty())
    save_run(run, Path(a.output))
    last = run.history[run.best_epoch - 1]
    vl = f"{last['valid_loss']:.3f}" if last["valid_loss"] is not None else "n/a"
    print(f"{a.model}: best validation loss {vl} at epoch {run.best_epoch} of {len(run.history)}, {run.train_s:.1f} s; "
          f"train {len(run.split.train)} / valid {len(run.split.valid)} / test {len(run.split.test)} tracks (test: {', '.join(run.split.test)})")
    print(f"trained on {len(run.trained_on)} dances of dataset revision {run.dataset_revision} (approved by people"
          + (f", plus {', '.join(a.include)}" if a.include else "") + "); the list is in run.json")
    print(f"run written to {a.output} (run.json, weights.safetensors, history.json, loss.html)")
    return 0


def cmd_retrain(a: argparse.Namespace) -> int:
    from baselines.cau.retrain import compare, gate, retrain
    from baselines.cau.train import load_run, save_run
    from dataset.store import Dataset

    if a.include is not None:
        _warn_include(a.include)
    ds = Dataset.open(a.ds)
    old, new, change = retrain(Path(a.run), ds, tuple(a.include) if a.include is not None else None, show_progress=sys.stderr.isatty())
    save_run(new, Path(a.output))
    print(f"retrained {new.train_config.model} on dataset revision {new.dataset_revision} (the old run: revision {old.dataset_revision}); "
          f"held out: {', '.join(new.split.test)}")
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
    from baselines.cau.retrain import find_runs
    from dataset.store import Dataset

    ds = Dataset.open(a.ds)
    runs = find_runs(ds, [Path(p) for p in a.search])
    man = ds.manifest()
    if not runs:
        print(f"no run under {', '.join(a.search)} was trained on {ds.root}")
        return 0
    print("| run | model | dataset revision | dances | held-out tracks | BLEU-4 steps (span) | BLEU-4 waits (span) |")
    print("|---|---|---|---|---|---|---|")
    for path, run in runs:
        rev = f"{run.dataset_revision}" + (" (current)" if run.manifest_checksum == man.checksum else "")
        sc = run.scores
        cells = [f"{sc['bleu4_steps']:.3f}", f"{sc['bleu4_waits']:.3f}"] if sc else ["-", "-"]
        print(f"| {path} | {run.train_config.model} | {rev} | {len(run.trained_on)} | {', '.join(run.split.test)} | " + " | ".join(cells) + " |")
    print(f"dataset {ds.root} is at revision {man.revision}")
    return 0


def cmd_crossval(a: argparse.Namespace) -> int:
    from baselines.cau.protocol import crossval, default_variants
    from baselines.cau.report import crossval_table
    from dataset.store import Dataset

    ds = Dataset.open(a.ds)
    variants = default_variants(a.models, a.seed, a.epochs, a.patience)
    res = crossval(ds, variants, n_folds=a.folds, seed=a.seed, out=Path(a.output), method=a.method,
                   log=lambda m: print(m, file=sys.stderr, flush=True))
    print(crossval_table(res, [v.name for v in variants]))
    print(f"folds, runs, generated dances and results.json written to {a.output}")
    return 0


def cmd_evaluate(a: argparse.Namespace) -> int:
    from baselines.cau.score import evaluate_predictions, evaluate_runs, format_table
    from dataset.store import Dataset

    ds = Dataset.open(a.ds)
    if a.predictions:
        rows, sig = evaluate_predictions(ds, Path(a.predictions))
    else:
        if not a.runs:
            raise DatasetError("give one or more RUN directories, or --predictions DIR")
        rows, sig = evaluate_runs(ds, [Path(r) for r in a.runs], method=a.method, seed=a.seed, mode=a.mode)
    print(format_table(rows))
    print(f"BLEU: sacrebleu corpus BLEU-n, {sig}; SOD/EOD excluded; with waits: a NIL per grid beat before the start, steps only: NILs removed; "
          f"generation: {a.method + ', ' + a.mode if not a.predictions else 'given'}")
    return 0


def cmd_predict(a: argparse.Namespace) -> int:
    from baselines.cau.predict import predict_file

    t = time.perf_counter()
    res = predict_file(Path(a.run), Path(a.music), a.dance_type, method=a.method, seed=a.seed, temperature=a.temperature,
                       into=Path(a.into) if a.into else None, start_s=a.start_s, end_s=a.end_s)
    print(f"starts on grid beat {res.start_beat} at {res.music.beat_time(res.start_beat):.2f} s")
    for tok, b, n, ts in res.steps:
        print(f"{b:5d}  {ts:8.2f} s  {n:3d} beats  {tok}")
    print(f"{len(res.steps)} steps ({res.ended_by}); features {res.features_s:.1f} s, generation {res.generate_s * 1000:.0f} ms; total {time.perf_counter() - t:.1f} s")
    print(f"settings: {res.settings}")
    if res.choreography_id:
        print(f"written to {a.into} as draft {res.choreography_id} of track {res.track_id}; open it in the annotator to correct it")
    return 0


def register(sub) -> None:
    s = sub.add_parser("train", help="train a model on a dataset")
    tsub = s.add_subparsers(dest="what", required=True)
    s = tsub.add_parser("cau", help="train a CAU prediction model")
    s.add_argument("ds")
    s.add_argument("--model", required=True, choices=("choreonet", "nonrecurrent", "onetoone", "ngram"))
    s.add_argument("-o", "--output", required=True, help="run directory")
    s.add_argument("--epochs", type=int, default=100)
    s.add_argument("--patience", type=int, default=12, help="stop after this many epochs without a better validation loss")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--heldout", type=int, default=5, help="held-out test tracks (chosen by the seed)")
    s.add_argument("--folds", type=int, help="k-fold over tracks instead of --heldout")
    s.add_argument("--fold", type=int, default=0)
    s.add_argument("--include", nargs="+", default=[], choices=("submitted", "drafts", "model"),
                   help="train also on these besides dances approved by people (drafts and model output are warned about)")
    s.set_defaults(func=cmd_train)

    s = sub.add_parser("retrain", help="retrain a run on the dataset as it is now, compare with it, and gate regressions")
    s.add_argument("run", help="the run to retrain: its model, configs and held-out tracks are reused")
    s.add_argument("ds")
    s.add_argument("-o", "--output", required=True, help="the new run directory")
    s.add_argument("--include", nargs="+", choices=("submitted", "drafts", "model"), help="default: what the old run included")
    s.add_argument("--fail-below", metavar="RUN", help="exit 1 when the new run scores below RUN by more than --margin (BLEU-4 steps only, span)")
    s.add_argument("--margin", type=float, default=0.02)
    s.set_defaults(func=cmd_retrain)

    s = sub.add_parser("runs", help="list the runs trained on a dataset, with their held-out scores")
    s.add_argument("ds")
    s.add_argument("--search", nargs="+", default=["."], help="directories searched for runs (default: the current one)")
    s.set_defaults(func=cmd_runs)

    s = sub.add_parser("evaluate", help="score models")
    esub = s.add_subparsers(dest="what", required=True)
    s = esub.add_parser("cau", help="BLEU-1..4 of CAU sequences on the runs' held-out tracks")
    s.add_argument("items", nargs="+", metavar="RUN... DS", help="run directories, then the dataset")
    s.add_argument("--predictions", help="score ChoreoNet-format JSON predictions in this directory instead of runs")
    s.add_argument("--method", choices=("greedy", "sample", "beam"), default="greedy")
    s.add_argument("--mode", choices=("free", "span", "steps"), default="free",
                   help="free: the model chooses start and end; span: the expert's span is given; steps: the expert's number of steps")
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=lambda a: cmd_evaluate(argparse.Namespace(**{**vars(a), "runs": a.items[:-1], "ds": a.items[-1]})))

    s = sub.add_parser("predict", help="generate a CAU sequence for a music file")
    s.add_argument("run")
    s.add_argument("music")
    s.add_argument("--dance-type", required=True, choices=("C", "R", "T", "W"))
    s.add_argument("--method", choices=("greedy", "sample", "beam"), default="greedy")
    s.add_argument("--temperature", type=float, default=1.0)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--start-s", type=float, help="the dance starts here [s] (snapped to the nearest beat); default: the model chooses")
    s.add_argument("--end-s", type=float, help="the dance fills the music up to here [s]; default: the model ends it")
    s.add_argument("--into", help="also write it as a draft choreography into this dataset")
    s.set_defaults(func=cmd_predict)

    s = sub.add_parser("crossval", help="the evaluation protocol: k-fold over tracks, every model")
    csub = s.add_subparsers(dest="what", required=True)
    s = csub.add_parser("cau", help="k-fold cross-validation of CAU prediction models (BLEU with waits and steps only, start, length)")
    s.add_argument("ds")
    s.add_argument("-o", "--output", required=True, help="directory for the fold assignment, runs, generated dances and results.json")
    s.add_argument("--models", nargs="+", default=["choreonet", "nonrecurrent", "onetoone", "ngram"],
                   choices=("choreonet", "nonrecurrent", "onetoone", "ngram"))
    s.add_argument("--folds", type=int, default=5)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--epochs", type=int, default=100)
    s.add_argument("--patience", type=int, default=12)
    s.add_argument("--method", choices=("greedy", "sample", "beam"), default="greedy")
    s.set_defaults(func=cmd_crossval)

