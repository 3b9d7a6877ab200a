"""RESULTS.md from one command: the k-fold of every CAU model, then each section computed from its runs.

In order: ``results_cau.py`` (trains every variant on the release's folds and writes the file; the marked sections
the others write are kept), then on its crossval folder ``results_headline.py`` (the nested default), then
``results_protocols.py`` (protocols, controls, timing), ``results_timing.py`` (the timing priors), and
``results_suggest.py`` (the suggestion strip's figures). Each section names its own command, machine, seeds and
time; this script prints the total. On a 2-core machine the whole takes a few hours, most of it the training.

Run: python benchmarks/results_all.py --work DIR [--dataset DS] [--folds 5] [--seed 0]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--work", required=True, help="where the runs, folds and the imported release go (kept)")
    p.add_argument("--dataset", help="a dataset with features (default: the release imported into --work)")
    p.add_argument("--folds", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    work = Path(a.work)
    ds = a.dataset or str(work / "ds")
    runs = str(work / "crossval")
    seed = ["--seed", str(a.seed)]
    steps = [
        ["results_cau.py", "--work", str(work), "--folds", str(a.folds), *seed]
        + (["--dataset", a.dataset] if a.dataset else []),
        ["results_headline.py", "--dataset", ds, "--runs", runs, *seed, "--write"],
        ["results_protocols.py", "--dataset", ds, "--runs", runs, *seed],
        ["results_timing.py", "--dataset", ds, "--runs", runs, *seed],
        ["results_suggest.py", "--dataset", ds, "--runs", runs, "--folds", str(a.folds), *seed],
    ]
    t0 = time.perf_counter()
    for cmd in steps:
        t1 = time.perf_counter()
        print("running: python benchmarks/" + " ".join(cmd), flush=True)
        done = subprocess.run([sys.executable, str(HERE / cmd[0]), *cmd[1:]])
        if done.returncode:
            print(f"{cmd[0]} failed (exit {done.returncode}); RESULTS.md holds what finished", file=sys.stderr)
            return done.returncode
        print(f"{cmd[0]}: {(time.perf_counter() - t1) / 60:.1f} min", flush=True)
    print(f"RESULTS.md written in {(time.perf_counter() - t0) / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
