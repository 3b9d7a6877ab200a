"""RESULTS.md's headline: the default decoding chosen on each fold's training side, scored on its held-out tracks.

RESULTS.md's k-fold tables score every variant on the held-out folds; picking the best row there would be a choice
made on the test folds. Here the choice is nested: for each fold, the decodings (:data:`CANDIDATES`) generate the
dances of the fold's *validation* tracks (inside its training side: early stopping read them, the network and its
n-gram did not learn from them), the one with the higher mean corpus BLEU-4 (steps only) over the free and span
protocols wins, and only that decoding is scored on the fold's held-out tracks. The headline is the pooled held-out
score of those choices with a bootstrap 95 % interval over dances; the frozen default of the code
(:data:`choreo.baselines.cau.generate.DEFAULT_METHOD`) is compared with the folds' majority choice. The fusion weight
is chosen on the validation tracks at training already; ensembles stay an ablation (the default is one model).

Run: python benchmarks/results_headline.py --dataset DS --runs CV [--model choreonet] [--seed 0] [--resamples 1000]
[--write]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from sections import markers, replace_section  # noqa: E402

BEGIN, END = markers("results_headline")
CANDIDATES = ("greedy", "mbr")
CHOOSE_ON = ("free", "span")
REPORT = ("free", "span", "steps")


def choose(ds, runs: Path, model: str, seed: int, n_resamples: int, log) -> dict:
    from choreo.baselines.cau.data import load_corpus
    from choreo.baselines.cau.evaluation import (
        _stats,  # the per-dance sacrebleu statistics the bootstrap resamples
        corpus_scores,
        fold_jobs,
        score_dance,
    )
    from choreo.baselines.cau.metrics import paired_bootstrap

    jobs, music = fold_jobs(ds, runs, model)
    dances, _, _ = load_corpus(ds, jobs[0][0].vocab, include=())
    folds, held = [], {p: [] for p in REPORT}
    for k, (run, test) in enumerate(jobs):
        valid = [d for d in dances if d.has_music and d.track_id in set(run.split.valid)]
        inner = {}
        for m in CANDIDATES:
            per = [
                corpus_scores([score_dance(run, d, music[d.track_id], p, method=m, seed=seed) for d in valid])["bleu4"]
                for p in CHOOSE_ON
            ]
            inner[m] = sum(per) / len(per)
        pick = max(CANDIDATES, key=lambda m: (inner[m], -CANDIDATES.index(m)))
        for p in REPORT:
            held[p] += [score_dance(run, d, music[d.track_id], p, method=pick, seed=seed) for d in test]
        folds.append({"fold": k, "valid_dances": len(valid), "inner_bleu4": inner, "chosen": pick, "test": len(test)})
        log(f"fold {k}: {len(valid)} validation dances, {inner} -> {pick}")
    out = {"folds": folds, "headline": {}}
    for p in REPORT:
        s = _stats(held[p], False)
        b = paired_bootstrap(s, s, n_resamples=n_resamples, seed=seed)
        out["headline"][p] = {"bleu4": b.a, "ci95": list(b.a_ci95), "dances": len(held[p])}
    return out


def section(res: dict, cmd: str, seconds: float, default: str) -> str:
    votes = Counter(f["chosen"] for f in res["folds"])
    major = votes.most_common(1)[0][0]
    lines = [
        BEGIN,
        "## Headline: the default decoding chosen on the training side only",
        "",
        f"Produced by `{cmd}`; do not edit by hand. Machine: {platform.machine()}, {os.cpu_count()} cores, CPU only; "
        f"{seconds / 60:.1f} min, load average {os.getloadavg()[0]:.1f} at the end.",
        "",
        "For each fold the decodings "
        + ", ".join(f"`{m}`" for m in CANDIDATES)
        + " generate the dances of the fold's validation tracks (part of its training side); the higher mean corpus "
        "BLEU-4 (steps only) over the "
        + " and ".join(f"*{p}*" for p in CHOOSE_ON)
        + " protocols wins, and only the winner is scored on the fold's held-out tracks. No choice looks at a "
        "held-out dance. The fusion weight was chosen on the validation tracks at training; ensembles of 3 stay an "
        "ablation (the default is one model).",
        "",
        "| fold | validation dances | "
        + " | ".join(f"BLEU-4 on validation, {m}" for m in CANDIDATES)
        + " | chosen | held-out dances |",
        "|---|---|" + "---|" * len(CANDIDATES) + "---|---|",
    ]
    for f in res["folds"]:
        lines.append(
            f"| {f['fold']} | {f['valid_dances']} | "
            + " | ".join(f"{f['inner_bleu4'][m]:.3f}" for m in CANDIDATES)
            + f" | {f['chosen']} | {f['test']} |"
        )
    lines += [
        "",
        "| protocol | BLEU-4 steps only, held-out, pooled | 95 % interval | dances |",
        "|---|---|---|---|",
    ]
    for p, h in res["headline"].items():
        lines.append(f"| {p} | {h['bleu4']:.3f} | [{h['ci95'][0]:.3f}, {h['ci95'][1]:.3f}] | {h['dances']} |")
    lines += [
        "",
        f"The folds chose {', '.join(f'{m} {n} time' + ('s' if n != 1 else '') for m, n in votes.items())}; the "
        f"code's frozen default (`generate.DEFAULT_METHOD`, used by `choreo predict`, `choreo synthesize` and the "
        f"annotator's model draft) is `{default}`"
        + (", the folds' majority." if default == major else f", not the folds' majority `{major}`."),
        "Intervals: percentile bootstrap over held-out dances of sacrebleu's per-dance statistics (1000 resamples, "
        "seed 0).",
        END,
    ]
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", required=True)
    p.add_argument("--runs", required=True, help="a crossval output folder (RUNS/<model>/fold<k>)")
    p.add_argument("--model", default="choreonet")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resamples", type=int, default=1000)
    p.add_argument("--write", action="store_true", help="write the section into RESULTS.md")
    a = p.parse_args()
    from choreo.baselines.cau.generate import DEFAULT_METHOD
    from choreo.dataset.store import Dataset

    t0 = time.perf_counter()
    res = choose(Dataset.open(a.dataset), Path(a.runs), a.model, a.seed, a.resamples, lambda m: print(m, flush=True))
    cmd = "python benchmarks/results_headline.py " + " ".join(sys.argv[1:])
    text = section(res, cmd, time.perf_counter() - t0, DEFAULT_METHOD)
    print(json.dumps(res, indent=1))
    print(text)
    if a.write:
        path = REPO / "RESULTS.md"
        path.write_text(replace_section(path.read_text(), text, "results_headline"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
