"""Where free generation starts and stops, and how much it repeats, before and after the timing priors; writes
RESULTS.md's "Free generation: timing priors and repeats".

Reads the runs a ``choreo crossval cau DS -o RUNS`` left (``RUNS/<model>/fold<k>``; nothing is trained here). The
settings of :class:`choreo.baselines.cau.priors.TimingSettings` are chosen on each fold's validation tracks (the
neural run's: early stopping read them, neither its network nor its n-gram learned from them), in this order:
the start weight by the lowest median start error, then the end weight by the lowest median |log length ratio|,
then the repeat limit, on where it does not lower the validation dances' corpus BLEU-4 (steps only); ties go to
the smaller weight and to off. The frozen default is the median of the folds' weights and the folds' majority on
the repeat limit; the held-out dances (each scored by the run that never saw its track) are then generated free,
greedy, without the priors, with them, and with them and the repeat limit, by the neural model and the n-gram.

Run: python benchmarks/results_timing.py --dataset DS --runs RUNS [--model choreonet] [--floor ngram] [--seed 0]
[--resamples 1000] [--out RESULTS.md] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

from choreo.baselines.cau.data import load_corpus
from choreo.baselines.cau.evaluation import Scored, fold_jobs, scored_of, timing
from choreo.baselines.cau.generate import free_span, generate
from choreo.baselines.cau.metrics import (
    bleu_from_statistics,
    bleu_statistics,
    paired_bootstrap,
    without_waits,
)
from choreo.baselines.cau.priors import DEFAULT_TIMING, NO_TIMING, REPEAT_ORDER, START_SCALE_BEATS, TimingSettings
from choreo.dataset.store import Dataset

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from sections import markers, replace_section  # noqa: E402

BEGIN, END = markers("results_timing")
WEIGHTS = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)  # the grid of start and end weights tried on validation tracks


def scored(d, g, own) -> Scored:
    """A generated dance as the timing figures read it (as :func:`choreo.baselines.cau.evaluation.score_dance`)."""
    return scored_of(d, g, own, own.track_id)


def free(run, d, music, settings: TimingSettings) -> Scored:
    g = generate(run.model, run.vocab, music[d.track_id], d.dance_type, timing=settings, **run.decoding())
    return scored(d, g, music[d.track_id])


def _bleu(sc: list[Scored]) -> float:
    return bleu_from_statistics(bleu_statistics([without_waits(s.hyp) for s in sc], [s.ref for s in sc]).sum(0))


def choose(run, valid, music) -> dict:
    """The settings chosen on one run's validation dances, with the figures that chose them."""
    lm = run.lm

    def spans(s: TimingSettings) -> list[tuple[int, int | None]]:
        return [free_span(run.model, run.vocab, music[d.track_id], d.dance_type, lm=lm, timing=s) for d in valid]

    def start_err(s):
        return float(np.median([abs(a - int(d.start_beat)) for (a, _), d in zip(spans(s), valid)]))

    def length_err(s):
        out = []
        for (a, e), d in zip(spans(s), valid):
            n = (e - a) if e is not None else len(music[d.track_id].grid_s) - a
            out.append(abs(np.log(max(n, 1) / d.total_beats)))
        return float(np.median(out))

    se = {w: start_err(TimingSettings(start_weight=w)) for w in WEIGHTS}
    ws = min(WEIGHTS, key=lambda w: (se[w], w))
    le = {w: length_err(TimingSettings(start_weight=ws, end_weight=w)) for w in WEIGHTS}
    we = min(WEIGHTS, key=lambda w: (le[w], w))
    bl = {
        on: _bleu(
            [free(run, d, music, TimingSettings(start_weight=ws, end_weight=we, limit_repeats=on)) for d in valid]
        )
        for on in (False, True)
    }
    return {
        "fold": run.split.fold,
        "valid_dances": len(valid),
        "start_weight": ws,
        "end_weight": we,
        "limit_repeats": bl[True] >= bl[False],
        "start_error_by_weight": se,
        "abs_log_length_ratio_by_weight": le,
        "bleu4_by_repeat_limit": {str(k): v for k, v in bl.items()},
    }


def figures(ds: Dataset, runs: Path, model: str, floor: str, seed: int, n_resamples: int, log) -> dict:
    jobs, music = fold_jobs(ds, runs, model)
    fjobs, _ = fold_jobs(ds, runs, floor)
    dances, _, _ = load_corpus(ds, jobs[0][0].vocab, include=())
    choices = []
    for run, _ in jobs:
        valid = [d for d in dances if d.has_music and d.track_id in set(run.split.valid)]
        choices.append(choose(run, valid, music))
        log(
            f"fold {run.split.fold}: {choices[-1]['start_weight']}, {choices[-1]['end_weight']}, "
            f"{choices[-1]['limit_repeats']}"
        )
    frozen = TimingSettings(
        start_weight=float(np.median([c["start_weight"] for c in choices])),
        end_weight=float(np.median([c["end_weight"] for c in choices])),
        limit_repeats=sum(c["limit_repeats"] for c in choices) * 2 > len(choices),
    )
    settings = {
        "before": NO_TIMING,
        "priors": dataclasses.replace(frozen, limit_repeats=False),
        "priors_repeats": dataclasses.replace(frozen, limit_repeats=True),
    }
    res: dict = {
        "model": model,
        "floor": floor,
        "choices": choices,
        "frozen": dataclasses.asdict(frozen),
        "code_default": dataclasses.asdict(DEFAULT_TIMING),
        "settings": {},
        "by": {},
    }
    res["settings"] = {k: dataclasses.asdict(v) for k, v in settings.items()}
    for name, js in ((model, jobs), (floor, fjobs)):
        res["by"][name] = {}
        sc = {k: [free(run, d, music, s) for run, test in js for d in test] for k, s in settings.items()}
        for k, v in sc.items():
            t = {"all": timing(v)}
            for dt in sorted({s.dance_type for s in v}):
                t[dt] = timing([s for s in v if s.dance_type == dt])
            res["by"][name][k] = {"timing": t, "bleu4": _bleu(v)}
        for k in ("priors", "priors_repeats"):
            stats = [
                bleu_statistics([without_waits(s.hyp) for s in sc[x]], [s.ref for s in sc[x]]) for x in (k, "before")
            ]
            res["by"][name][k]["vs_before"] = paired_bootstrap(*stats, n_resamples=n_resamples, seed=seed).row()
        log(f"{name}: scored")
    return res


def _fmt(v: dict) -> str:
    return (
        f"{v['start_error_beats']:.1f} | {v['end_error_beats']:.1f} | {v['length_ratio']:.2f} | "
        f"{v['distinct4_share'][0]:.2f} ({v['distinct4_share'][1]:.2f}) | "
        f"{v['longest_loop'][0]:.0f} / {v['longest_loop_max'][0]} ({v['longest_loop'][1]:.0f} / "
        f"{v['longest_loop_max'][1]}) | {v['edit_rate']:.2f}"
    )


def section(res: dict, cmd: str, machine: str, seconds: float, n_resamples: int, seed: int) -> str:
    fz = res["frozen"]
    lines = [
        "## Free generation: timing priors and repeats",
        "",
        f"Produced by `{cmd}` in {seconds / 60:.1f} min from the runs of `choreo crossval cau` (nothing trained here); "
        f"do not edit by hand. {machine}.",
        "",
        "Free generation (greedy) weighs the start head with a start prior (a Laplace density of scale "
        f"{START_SCALE_BEATS:g} beats around the type's most common start in training) and the end head with a "
        "length prior (a kernel density of the type's training lengths, in grid beats; a dance may outlast the "
        "detected grid where the type's dances do); the n-gram, without heads, takes the priors' usual start and "
        f"length and fills that span. The repeat limit blocks a step that would make a {REPEAT_ORDER}-gram occur more "
        "often than in any training dance of the type (`choreo.baselines.cau.priors`). Settings chosen on each "
        f"fold's {res['model']} validation tracks alone (weights from {', '.join(f'{w:g}' for w in WEIGHTS)}): the "
        "start weight by the lowest median start error, then the end weight by the lowest median |log length ratio|, "
        "then the repeat limit on where it does not lower the validation dances' BLEU-4 (steps only); ties to the "
        "smaller weight and to off. The held-out dances make no choice.",
        "",
        "| fold | validation dances | start weight | end weight | repeat limit | validation BLEU-4 without / with the "
        "limit |",
        "|---|---|---|---|---|---|",
    ]
    for c in res["choices"]:
        b = c["bleu4_by_repeat_limit"]
        lines.append(
            f"| {c['fold']} | {c['valid_dances']} | {c['start_weight']:g} | {c['end_weight']:g} | "
            f"{'on' if c['limit_repeats'] else 'off'} | {b['False']:.3f} / {b['True']:.3f} |"
        )
    lines += [
        "",
        f"Frozen default (the folds' median weights, their majority on the limit): start weight "
        f"{fz['start_weight']:g}, end weight {fz['end_weight']:g}, repeat limit "
        f"{'on' if fz['limit_repeats'] else 'off'}"
        + ("" if fz == res["code_default"] else f" (the code's `DEFAULT_TIMING` differs: {res['code_default']})")
        + "; `choreo predict`, `choreo synthesize` and the annotator's model draft decode with it "
        "(`DEFAULT_TIMING`), the evaluation commands without it unless told.",
        "",
        "Held-out dances, free, per type: start and end error = median |generated - expert's| [beats]; length ratio "
        "= median generated / expert beats; distinct 4-grams = median share of a dance's 4-grams that are distinct; "
        "longest loop = median / max steps of the longest stretch repeating a cycle of 1-8 steps; the expert's in "
        "brackets; edit rate = Levenshtein distance / the expert's steps (corpus). *before*: the heads alone (the "
        "paper's); *priors*: the frozen weights, no limit; *priors + limit*: the frozen default. Target: median start "
        "error <= 2 beats, median length ratio 0.8-1.25.",
        "",
        "| model | decoding | type | dances | start error | end error | length ratio | distinct 4-grams | longest loop "
        "| edit rate |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    names = {"before": "before", "priors": "priors", "priors_repeats": "priors + limit"}
    for m in (res["model"], res["floor"]):
        for k, label in names.items():
            for dt, v in res["by"][m][k]["timing"].items():
                lines.append(f"| {m} | {label} | {dt} | {v['dances']} | {_fmt(v)} |")
    lines += [
        "",
        f"BLEU-4 (steps only) of the free dances, pooled, and the paired difference from *before* (bootstrap over "
        f"dances, {n_resamples} resamples, seed {seed}, 95 %):",
        "",
        "| model | before | priors (minus before) | priors + limit (minus before) |",
        "|---|---|---|---|",
    ]
    for m in (res["model"], res["floor"]):
        r = res["by"][m]

        def d(k):
            v = r[k]["vs_before"]
            lo, hi = v["diff_ci95"]
            return f"{r[k]['bleu4']:.3f} ({v['diff']:+.3f} [{lo:+.3f}, {hi:+.3f}])"

        lines.append(f"| {m} | {r['before']['bleu4']:.3f} | {d('priors')} | {d('priors_repeats')} |")
    lines += ["", targets_sentence(res), ""]
    return "\n".join([BEGIN, *lines, END])


def targets_sentence(res: dict) -> str:
    """Which types meet the targets with the frozen default, per model."""
    parts = []
    for m in (res["model"], res["floor"]):
        t = res["by"][m]["priors_repeats"]["timing"]
        ok_s = [dt for dt, v in t.items() if dt != "all" and v["start_error_beats"] <= 2]
        ok_l = [dt for dt, v in t.items() if dt != "all" and 0.8 <= v["length_ratio"] <= 1.25]
        miss = [dt for dt in t if dt != "all" and dt not in ok_s]
        parts.append(
            f"{m}: start error within 2 beats for {', '.join(ok_s) or 'no type'}, length ratio within 0.8-1.25 for "
            f"{', '.join(ok_l) or 'no type'}"
            + (
                f"; the start of {', '.join(miss)} stays off by "
                + ", ".join(f"{t[dt]['start_error_beats']:.0f}" for dt in miss)
                + " beats"
                if miss
                else ""
            )
        )
    return (
        "Targets met with the frozen default, per type: "
        + "; ".join(parts)
        + ". Neither the type's usual start nor the start head finds where an expert starts a Cha-cha or a Rumba: "
        "the experts' own starts of these types spread over 0-40 beats, so a start chosen without the music's "
        "phrasing misses most of them."
    )


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", required=True)
    p.add_argument("--runs", required=True)
    p.add_argument("--model", default="choreonet")
    p.add_argument("--floor", default="ngram")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resamples", type=int, default=1000)
    p.add_argument("--out", default=str(REPO / "RESULTS.md"))
    p.add_argument("--json")
    a = p.parse_args()
    torch.set_num_threads(1)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    res = figures(
        Dataset.open(a.dataset),
        Path(a.runs),
        a.model,
        a.floor,
        a.seed,
        a.resamples,
        lambda m: print(m, file=sys.stderr),
    )
    seconds = time.perf_counter() - t0
    machine = (
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, 1 thread, torch {torch.__version__}, CPU only; "
        f"load average (1 min) {load0:.1f} at the start and {os.getloadavg()[0]:.1f} at the end"
    )
    cmd = (
        f"python benchmarks/results_timing.py --dataset {a.dataset} --runs {a.runs} --model {a.model} "
        f"--floor {a.floor} --seed {a.seed} --resamples {a.resamples}"
    )
    out = Path(a.out)
    text = out.read_text() if out.exists() else ""
    out.write_text(replace_section(text, section(res, cmd, machine, seconds, a.resamples, a.seed), "results_timing"))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1, default=str))
    print(f"{out}: the timing section written ({seconds:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
