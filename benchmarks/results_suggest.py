"""Next-CAU suggestions of a k-fold's runs on their held-out dances; writes RESULTS.md's "Suggestions (k-fold)".

Reads the runs a ``choreo crossval cau DS -o RUNS`` left (``RUNS/<model>/fold<k>``; nothing is trained here) and
gives, per model and per fold, what the annotator's strip would have done for the held-out dances
(:func:`choreo.baselines.cau.protocol.suggestion_figures`, :mod:`choreo.baselines.cau.simulate` for the costs):
hit rates @1/3/5/9, a simulated choreographer's actions per step with suggestions and with the palette alone,
their ratio, the same with the music of another track of the dance's type (the shuffled-music control), with paired
bootstrap 95 % intervals over dances, per dance type, and the paired difference of each model from the first.
Only the section between the markers below is replaced (appended when RESULTS.md has none); the rest of the file
belongs to ``benchmarks/results_cau.py``.

Run: python benchmarks/results_suggest.py --dataset DS --runs RUNS [--models ngram choreonet] [--folds 5]
[--seed 0] [--n-boot 1000] [--out RESULTS.md] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import asdict
from pathlib import Path

import torch

from choreo.baselines.cau.data import build_vocabulary, load_corpus
from choreo.baselines.cau.protocol import suggestion_figures
from choreo.baselines.cau.simulate import (
    ACCEPT_ACTIONS,
    BEATS_EDIT_ACTIONS,
    CONTINUATION_KEYS,
    PALETTE_ACTIONS,
    STRIP_ACTIONS,
    WEIGHT_GRID,
    paired_difference,
    traces_of,
    weights_text,
)
from choreo.baselines.cau.train import load_run
from choreo.dataset.store import Dataset

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from sections import markers, replace_section  # noqa: E402

BEGIN, END = markers("results_suggest")
KS = ("1", "3", "5", "9")
TARGETS = (("hit rate @5", ">=", 0.90), ("hit rate @1", ">=", 0.70), ("actions ratio", "<=", 0.35))


def _ci(v: list[float], digits: int = 3, sign: bool = False) -> str:
    f = f"{{:+.{digits}f}}" if sign else f"{{:.{digits}f}}"
    return f"[{f.format(v[0])}, {f.format(v[1])}]"


def _holds_zero(v: list[float]) -> bool:
    return v[0] <= 0 <= v[1]


def figures(
    ds: Dataset, runs: Path, models: list[str], n_folds: int, seed: int, n_boot: int, log, done: dict | None = None
) -> dict:
    """model -> suggestion_figures over its folds' saved runs (``done``: models already computed, kept)."""
    vocab = build_vocabulary(ds)
    dances, music, _ = load_corpus(ds, vocab, include=())  # the corpus crossval trains and tests on
    out = {}
    for m in models:
        if done and m in done:
            out[m] = done[m]
            log(f"{m}: kept from the earlier --json ({out[m]['seconds']:.0f} s then)")
            continue
        t0 = time.perf_counter()
        load0 = os.getloadavg()[0]
        folds = []
        for k in range(n_folds):
            run = load_run(runs / m / f"fold{k}")
            test = [d for d in dances if d.has_music and d.track_id in set(run.split.test)]
            folds.append((run, test))
        out[m] = suggestion_figures(folds, dances, music, seed=seed, n_boot=n_boot)
        out[m]["seconds"] = time.perf_counter() - t0
        out[m]["load_average"] = [load0, os.getloadavg()[0]]  # 1 min, at its start and end
        out[m]["settings"]["runs"] = str(runs / m)
        log(f"{m}: {out[m]['seconds']:.0f} s")
    return out


def section(res: dict, models: list[str], cmd: str, machine: str, seed: int, n_boot: int) -> str:
    first = models[0]
    took = "; ".join(
        f"{m} {res[m]['seconds'] / 60:.1f} min (load average {res[m]['load_average'][0]:.1f} at its start, "
        f"{res[m]['load_average'][1]:.1f} at its end)"
        for m in models
    )
    lines = [
        "## Suggestions (k-fold)",
        "",
        f"Produced by `{cmd}` from the runs of `choreo crossval cau` (5 folds over the tracks with music, stratified "
        f"by dance type, seed {seed}); do not edit by hand. {machine}. Time taken (a model kept by `--reuse`: "
        f"its time and load when it was computed): {took}. The folds hold the {res[first]['n_dances']} dances "
        "with music; the dances without music only train.",
        "",
        "Each held-out dance is rebuilt from empty in the expert's order on the expert's span by a simulated "
        "choreographer (`choreo.baselines.cau.simulate`) with the strip of the annotator: the next-CAU suggestions "
        "(the run's model, or the grammar for the n-gram, fused with the retrieved training passages and the "
        "dance's recent CAUs) and the greedy continuation. Hit rate @k: the expert's CAU among the first k "
        "suggestions (NIL waits left out). Actions: a strip key (keys 1-9) "
        f"{STRIP_ACTIONS}; Shift+L accepts the continuation's first L <= {CONTINUATION_KEYS} steps for "
        f"{ACCEPT_ACTIONS} when they are the expert's next steps (a longer match takes several accepts, re-predicted "
        f"after each); else the palette: {PALETTE_ACTIONS} (the CAU selectbox: click, type, pick; Place; the "
        f"palette has no recent-CAU buttons, the strip carries the recent CAUs); +{BEATS_EDIT_ACTIONS} for "
        "a step whose beats are not its CAU's usual count. *Palette alone*: the same dances with the palette only. "
        "Ratio: actions with suggestions / palette alone, pooled over the dances. *Another track's music*: the same "
        "runs reading the music of another held-out track of the dance's type (drawn by numpy "
        f"`default_rng({seed})`); the n-gram reads no music, so its figures do not change. Intervals: paired "
        f"percentile bootstrap over dances, {n_boot} resamples, seed {seed}.",
        "",
        "Fusion weights (model or grammar / passage / recent) per fold, chosen from "
        + ", ".join(weights_text(asdict(w)) for w in WEIGHT_GRID)
        + " on the fold's training side alone, by the lowest actions ratio (ties: the higher hit rate @5, then "
        "that order): the n-gram by an inner 4-fold over its training dances (the grammar refitted on each inner "
        "fold's rest), ChoreoNet on its validation tracks' dances (which early stopping read, but neither the "
        "network nor its n-gram learned from), the training dances as passages. The held-out dances make no "
        "choice.",
        "",
        "### Per fold",
        "",
        "| model | fold | dances | steps | @1 | @3 | @5 | @9 | actions / step | palette alone | ratio | "
        "ratio, another track's music | weights |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in models:
        r = res[m]
        choice = {c["fold"]: c["chosen"] for c in r["settings"]["weight_choice"]}
        for f in r["by_fold"]:
            hr = " | ".join(f"{f['hit_rate'][k]:.3f}" for k in KS)
            lines.append(
                f"| {m} | {f['fold']} | {f['n_dances']} | {f['n_steps']} | {hr} | "
                f"{f['actions_per_step']['suggest']:.2f} | {f['actions_per_step']['palette']:.2f} | "
                f"{f['actions_ratio']:.3f} | {f['shuffled_music']['actions_ratio']:.3f} | "
                f"{weights_text(choice[f['fold']])} |"
            )
    lines += [
        "",
        "### All folds' held-out dances pooled, and per dance type (95 % intervals in brackets)",
        "",
        "| model | type | dances | steps | @1 | @3 | @5 | @9 | actions / step | palette alone | ratio | "
        "ratio, another track's music | music's gain @1 | music's gain in the ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in models:
        r = res[m]
        for dt, f in [*r["by_type"].items(), ("all", r)]:
            ci = f["ci95"]
            hr = " | ".join(f"{f['hit_rate'][k]:.3f} {_ci(ci['hit_rate'][k])}" for k in KS)
            lines.append(
                f"| {m} | {dt} | {f['n_dances']} | {f['n_steps']} | {hr} | {f['actions_per_step']['suggest']:.2f} | "
                f"{f['actions_per_step']['palette']:.2f} | {f['actions_ratio']:.3f} {_ci(ci['actions_ratio'])} | "
                f"{f['shuffled_music']['actions_ratio']:.3f} {_ci(ci['shuffled_actions_ratio'])} | "
                f"{_ci(ci['music_gain']['hit_rate']['1'], sign=True)} | "
                f"{_ci(ci['music_gain']['actions_ratio'], sign=True)} |"
            )
    lines += ["", "### The music, and the models against each other", ""]
    for m in models:
        r = res[m]
        if not r["settings"]["music_read"]:
            lines.append(f"- {m}: reads no music; the control is not applicable (the same figures).")
            continue
        g1, gr = r["ci95"]["music_gain"]["hit_rate"]["1"], r["ci95"]["music_gain"]["actions_ratio"]
        g5 = r["ci95"]["music_gain"]["hit_rate"]["5"]
        said = []
        for name, v in (("@1", g1), ("@5", g5), ("the actions ratio", gr)):
            said.append(f"{name} {_ci(v, sign=True)}" + (" (holds 0)" if _holds_zero(v) else ""))
        plain = (
            "every interval holds 0: on these dances the music's effect on the suggestions is not told apart from none"
            if all(_holds_zero(v) for v in (g1, g5, gr))
            else "not every interval holds 0"
        )
        lines.append(
            f"- {m}, own music minus another track's (paired over the same dances): {', '.join(said)}; {plain}."
        )
    for m in models[1:]:
        d = paired_difference(traces_of(res[m]), traces_of(res[first]), n_boot, seed)
        ci = d["ci95"]
        parts = [f"@{k} {d['hit_rate'][k]:+.3f} {_ci(ci['hit_rate'][k], sign=True)}" for k in ("1", "5")] + [
            f"ratio {d['actions_ratio']:+.3f} {_ci(ci['actions_ratio'], sign=True)}"
        ]
        better = [
            name
            for name, v, good in (
                ("@1", ci["hit_rate"]["1"], 1),
                ("@5", ci["hit_rate"]["5"], 1),
                ("the ratio", ci["actions_ratio"], -1),
            )
            if (v[0] > 0 if good > 0 else v[1] < 0)
        ]
        worse = [
            name
            for name, v, good in (
                ("@1", ci["hit_rate"]["1"], 1),
                ("@5", ci["hit_rate"]["5"], 1),
                ("the ratio", ci["actions_ratio"], -1),
            )
            if (v[1] < 0 if good > 0 else v[0] > 0)
        ]
        verdict = (
            f"{m} helps on {', '.join(better)}" + (f" and is worse on {', '.join(worse)}" if worse else "")
            if better
            else (
                f"{m} is worse on {', '.join(worse)}" if worse else "no difference told apart (every interval holds 0)"
            )
        )
        lines.append(
            f"- {m} minus {first} (paired over the same {d['n_dances']} dances): {', '.join(parts)}; {verdict}."
        )
    lines += ["", "### Targets", "", "| target | " + " | ".join(models) + " |", "|---|" + "---|" * len(models)]
    for name, op, bar in TARGETS:
        cells = []
        for m in models:
            r = res[m]
            v = r["actions_ratio"] if name == "actions ratio" else r["hit_rate"][name[-1]]
            ok = v >= bar if op == ">=" else v <= bar
            cells.append(f"{v:.3f} ({'met' if ok else 'not met'})")
        lines.append(f"| {name} {op} {bar:.2f} | " + " | ".join(cells) + " |")
    return "\n".join([BEGIN, *lines, END])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", required=True, help="the dataset the k-fold ran on")
    p.add_argument("--runs", required=True, help="the crossval output folder (RUNS/<model>/fold<k>)")
    p.add_argument("--models", nargs="+", default=["ngram", "choreonet"], help="the first is the reference")
    p.add_argument("--folds", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-boot", type=int, default=1000)
    p.add_argument("--out", default=str(REPO / "RESULTS.md"))
    p.add_argument("--json", help="also write every figure (and the traces) here")
    p.add_argument(
        "--reuse",
        action="store_true",
        help="keep the models the --json file already holds (same runs, seed, resamples)",
    )
    a = p.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    ds = Dataset.open(a.dataset)
    done = None
    if a.reuse and a.json and Path(a.json).exists():
        done = {
            m: r
            for m, r in json.loads(Path(a.json).read_text()).items()
            if r["settings"]["bootstrap"] == {**r["settings"]["bootstrap"], "seed": a.seed, "resamples": a.n_boot}
            and r["settings"].get("runs") == str(Path(a.runs) / m)
        }
    res = figures(ds, Path(a.runs), a.models, a.folds, a.seed, a.n_boot, lambda m: print(m, file=sys.stderr), done)
    seconds = time.perf_counter() - t0
    machine = f"Machine: {platform.machine()}, {os.cpu_count()} cores, 1 thread, torch {torch.__version__}, CPU only"
    cmd = "python benchmarks/results_suggest.py " + " ".join(
        [f"--dataset {a.dataset}", f"--runs {a.runs}", "--models " + " ".join(a.models), f"--folds {a.folds}"]
        + [f"--seed {a.seed}", f"--n-boot {a.n_boot}"]
        + ([f"--json {a.json}"] if a.json else [])
        + (["--reuse"] if a.reuse else [])
    )
    out = Path(a.out)
    text = out.read_text() if out.exists() else ""
    out.write_text(replace_section(text, section(res, a.models, cmd, machine, a.seed, a.n_boot), "results_suggest"))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    print(f"{out}: the suggestions section written ({seconds:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
