"""Train and score every CAU model on the real release; writes RESULTS.md (never edit it by hand).

Also the training benchmark: time to the best validation loss (target < 10 min on
2 cores for ChoreoNet) and generation time for a 4-minute song once its features
exist (target < 1 s).
Run: python benchmarks/results_cau.py [--epochs 300] [--seed 0] [--out RESULTS.md]
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import torch

from baselines.cau.data import dance_examples
from baselines.cau.evaluate import bleu_scores
from baselines.cau.generate import generate
from baselines.cau.train import MODEL_NAMES, TrainConfig, train
from dataset.music.pipeline import run_features
from dataset.recipes.choreonet import import_release
from dataset.store import Dataset

REPO = Path(__file__).resolve().parents[1]
SRC = REPO.parent / "shared" / "choreonet"
PAPER = {"choreonet": 0.704, "nonrecurrent": 0.539, "onetoone": 0.0823}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--epochs", type=int, default=300)
    ap.add_argument("--patience", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(REPO / "RESULTS.md"))
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        ds = Dataset.open(import_release(SRC, Path(tmp) / "ds").dataset)
        fs = run_features(ds, workers=2)
        print(f"release imported and features computed in {time.perf_counter() - t:.0f} s ({len(fs.results)} tracks)", flush=True)
        rows, split = [], None
        for model in MODEL_NAMES:
            cfg = TrainConfig(model=model, epochs=a.epochs, patience=a.patience, seed=a.seed)
            run, test = train(ds, cfg)
            split = run.split
            best = run.history[run.best_epoch - 1]
            per_epoch = run.train_s / max(len(run.history), 1)
            t = time.perf_counter()
            _, music, _ = dance_examples(ds, run.vocab, with_windows=False)
            hyps = [generate(run.model, run.vocab, music[e.track_id], e.dance_type).tokens for e in test]
            gen_s = (time.perf_counter() - t) / max(len(test), 1)
            scores, sig = bleu_scores(hyps, [e.references() for e in test])
            to_best = per_epoch * run.best_epoch
            rows.append((model, scores, run.best_epoch, len(run.history), run.train_s, to_best, best["valid_loss"], len(test), gen_s))
            print(f"{model}: BLEU-4 {scores[4]:.3f}, best epoch {run.best_epoch}/{len(run.history)}, {run.train_s:.0f} s "
                  f"(to best validation loss {to_best:.0f} s), generation {gen_s * 1000:.0f} ms per held-out song", flush=True)
        lengths = {e.track_id: len(music[e.track_id].grid_s) for e in test}
    lines = [
        "# CAU prediction on the ChoreoNet release",
        "",
        f"Produced by `python benchmarks/results_cau.py --epochs {a.epochs} --patience {a.patience} --seed {a.seed}`; do not edit by hand.",
        f"Machine: {platform.machine()}, {torch.get_num_threads()} threads, torch {torch.__version__}, CPU only.",
        "",
        f"Data: the release in `../shared/choreonet` ({len(split.train) + len(split.valid) + len(split.test)} tracks with audio and features; "
        f"dances without audio are left out). Split by track with seed {a.seed}: "
        f"{len(split.train)} training, {len(split.valid)} validation (early stopping and learning-rate schedule), "
        f"{len(split.test)} held-out test tracks: {', '.join(split.test)}. Nothing was tuned on the test tracks.",
        "",
        "Generation: Algorithm 1, greedy, restricted to the dance type's tokens, from grid beat 0 until EOD or the end of the music.",
        f"BLEU: sacrebleu corpus BLEU-n on 0..1, `{sig}` (BLEU-n = `max_ngram_order=n`), one reference per dance, SOD/EOD left out, NIL waits kept.",
        "",
        "| model | BLEU-1 | BLEU-2 | BLEU-3 | BLEU-4 | paper BLEU-4 | best epoch / epochs | training [s] | to best val. loss [s] | best val. NLL | test dances |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for model, sc, be, ne, ts, tb, vl, nt, _ in rows:
        vl_s = f"{vl:.3f}" if vl is not None else "-"
        lines.append(f"| {model} | {sc[1]:.3f} | {sc[2]:.3f} | {sc[3]:.3f} | {sc[4]:.3f} | {PAPER.get(model, '-')} | {be} / {ne} | {ts:.0f} | {tb:.0f} | {vl_s} | {nt} |")
    lines += ["", "Generation time per held-out song once features exist (ms): " + ", ".join(f"{r[0]} {r[8] * 1000:.0f}" for r in rows)
              + f" (songs of {min(lengths.values())}-{max(lengths.values())} beats).",
              "", "The paper's figures (BLEU-4 0.704, 0.539, 0.0823) are on its own 5 held-out pieces of a 62-piece set, which this copy of the release does not include; "
              "the numbers here are on the tracks listed above."]
    Path(a.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
