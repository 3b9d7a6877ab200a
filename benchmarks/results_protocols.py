"""Every protocol, the music controls and timing on a k-fold's held-out dances; writes RESULTS.md's "Protocols,
controls and timing".

Reads the runs a ``choreo crossval cau DS -o RUNS`` left (``RUNS/<model>/fold<k>``; nothing is trained here) and
scores each fold's held-out dances with :mod:`choreo.baselines.cau.evaluation`: free, span, steps (greedy) and
teacher-forced; the neural model also with another track's music and with none, and against the n-gram floor (the
floor's own fold runs, on the same dances), all as paired bootstrap 95 % intervals over the pooled held-out dances;
timing and repetition per dance type. Only the section between the markers below is replaced (appended when
RESULTS.md has none); the rest of the file belongs to the other ``benchmarks/results_*.py``.

Run: python benchmarks/results_protocols.py --dataset DS --runs RUNS [--model choreonet] [--floor ngram] [--seed 0]
[--resamples 1000] [--out RESULTS.md] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

from choreo.baselines.cau.data import load_corpus
from choreo.baselines.cau.evaluation import PROTOCOLS, corpus_scores, fold_jobs, score_jobs, summarise
from choreo.dataset.store import Dataset

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from sections import markers, replace_section  # noqa: E402

BEGIN, END = markers("results_protocols")
PAPER_BLEU4 = 0.704  # the paper's Table 1, ChoreoNet


def figures(ds: Dataset, runs: Path, model: str, floor: str, seed: int, n_resamples: int, log) -> dict:
    jobs, music = fold_jobs(ds, runs, model)
    fjobs, _ = fold_jobs(ds, runs, floor)
    if [sorted(d.name for d in x) for _, x in jobs] != [sorted(d.name for d in x) for _, x in fjobs]:
        raise SystemExit(f"{runs}: {model} and {floor} folds hold out different dances; they cannot be paired")
    t0 = time.perf_counter()
    ms = score_jobs(jobs, music, seed=seed, log=log)
    log(f"{model}: scored in {time.perf_counter() - t0:.0f} s")
    fs = score_jobs(fjobs, music, controls=False, seed=seed)
    sizes = [len(x) for _, x in jobs]
    res = {"model": model, "floor": floor, "folds": len(jobs)}
    for name, sc in ((model, ms), (floor, fs)):
        res[name] = summarise(sc, fs if name == model else None, n_resamples, seed)
        res[name]["per_fold"] = per_fold(sc, sizes)
    res["seen"] = seen_tracks(ds, jobs, music, seed)
    return res


SEEN_PROTOCOLS = ("free", "teacher_forced")


def seen_tracks(ds: Dataset, jobs: list, music: dict, seed: int) -> dict:
    """The same runs on the dances of the tracks they trained on (what a split that lets dances leak would score):
    protocol -> {"steps"|"waits": [corpus BLEU-4 per fold]}."""
    dances, _, _ = load_corpus(ds, jobs[0][0].vocab, include=())
    seen = [(run, [d for d in dances if d.has_music and d.track_id in set(run.split.train)]) for run, _ in jobs]
    sc = score_jobs(seen, music, protocols=SEEN_PROTOCOLS, controls=False, seed=seed)
    return {"dances": [len(x) for _, x in seen], **per_fold(sc, [len(x) for _, x in seen])}


def per_fold(scores: dict, sizes: list[int]) -> dict:
    """Protocol -> {"steps"|"waits": [corpus BLEU-4 of each fold's held-out dances]} (the own-music dances are in
    fold order)."""
    out: dict = {}
    for p, by in scores.items():
        own, at = by["own"], np.cumsum([0, *sizes])
        folds = [own[a:b] for a, b in zip(at[:-1], at[1:])]
        each = [corpus_scores(f) for f in folds]
        out[p] = {"steps": [c["bleu4"] for c in each], "waits": [c["bleu4_waits"] for c in each]}
    return out


def _mean_std(v: list[float]) -> str:
    return f"{np.mean(v):.3f} ± {np.std(v):.3f}"


def _ci(v: list[float], sign: bool = False) -> str:
    f = "{:+.3f}" if sign else "{:.3f}"
    return f"[{f.format(v[0])}, {f.format(v[1])}]"


def _diff(c: dict) -> str:
    lo, hi = c["diff_ci95"]
    return f"{c['diff']:+.3f} {_ci(c['diff_ci95'], True)}" + ("" if lo <= 0 <= hi else " *")


def section(res: dict, cmd: str, machine: str, seconds: float, seed: int, n_resamples: int) -> str:
    m, f = res["model"], res["floor"]
    mr, fr = res[m], res[f]
    tf = "teacher_forced"
    lines = [
        "## Protocols, controls and timing",
        "",
        f"Produced by `{cmd}` in {seconds / 60:.1f} min from the runs of `choreo crossval cau` (nothing trained here); "
        f"do not edit by hand. {machine}.",
        "",
        f"The {res['folds']} folds' held-out dances pooled ({mr['n_dances']} dances, each scored by the run that never "
        "saw its track). Protocols: **free** (the model picks start and end), **span** (the expert's start and end "
        "beat), **steps** (the expert's start and number of steps), greedy decoding; **teacher-forced**: each step "
        "predicted from the expert's previous steps and the music at the expert's beat of that step, the expert's "
        "span given, the top-scoring CAU of the decoder's fused step score (`choreo.baselines.cau.evaluation`); "
        "top-1 accuracy = share of the expert's steps predicted exactly. BLEU: "
        f"{mr['settings']['bleu'].split(', ', 1)[1]}, corpus BLEU-4 over the pooled dances, *steps only* (NILs "
        "removed) and *with waits* (a NIL per grid beat before the start, the paper's sequences). Intervals: paired "
        f"bootstrap over dances, {n_resamples} resamples, numpy `default_rng({seed})`, percentile 2.5-97.5 (the "
        "draws of sacrebleu's paired bootstrap); * = the interval excludes 0. Other track's music: another held-out "
        f"track of the dance's type, beat-aligned, drawn by `default_rng({seed})`; no music: m_t = 0 and the "
        "has-music input off, as training's music dropout. The n-gram is music-blind, so it has no music controls.",
        "",
        "| model | protocol | BLEU-4 steps only [95 % CI] | BLEU-4 with waits [95 % CI] | top-1 accuracy [95 % CI] | "
        "BLEU-4 steps only / with waits, mean ± std over folds |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in ((m, mr), (f, fr)):
        for p in PROTOCOLS:
            acc = f"{r['accuracy']['teacher_forced']:.3f} {_ci(r['accuracy']['ci95'])}" if p == tf else "-"
            lines.append(
                f"| {name} | {p} | {r['bleu4'][p]:.3f} {_ci(r['ci95'][p])} | {r['bleu4_waits'][p]:.3f} "
                f"{_ci(r['ci95_waits'][p])} | {acc} | {_mean_std(r['per_fold'][p]['steps'])} / "
                f"{_mean_std(r['per_fold'][p]['waits'])} |"
            )
    lines += [
        "",
        f"What the music adds: {m} minus a control on the same dances, BLEU-4 steps only (with waits below), "
        "paired 95 % intervals:",
        "",
        f"| protocol | {m} | minus another track's music | minus no music | minus the {f} floor |",
        "|---|---|---|---|---|",
    ]
    for form, label in (("steps", "steps only"), ("waits", "with waits")):
        for p in PROTOCOLS:
            c = mr["controls"][p]
            key = "bleu4" if form == "steps" else "bleu4_waits"
            lines.append(
                f"| {p} ({label}) | {mr[key][p]:.3f} | {_diff(c['other_music'][form])} | "
                f"{_diff(c['no_music'][form])} | {_diff(c['ngram'][form])} |"
            )
    ca = mr["controls"][tf]
    lines.append(
        f"| {tf} (top-1 accuracy) | {mr['accuracy']['teacher_forced']:.3f} | {_diff(ca['other_music']['accuracy'])} | "
        f"{_diff(ca['no_music']['accuracy'])} | {_diff(ca['ngram']['accuracy'])} |"
    )
    lines += ["", music_sentence(res)]
    seen = res["seen"]
    lines += [
        "",
        f"The same {m} runs scored on the dances of the tracks they trained on ({min(seen['dances'])}-"
        f"{max(seen['dances'])} a fold; what a split that lets dances leak into training would report), BLEU-4 "
        "steps only / with waits, mean ± std over folds:",
        "",
        "| protocol | held-out tracks (above) | the runs' own training tracks |",
        "|---|---|---|",
    ]
    for p in SEEN_PROTOCOLS:
        pf = mr["per_fold"][p]
        lines.append(
            f"| {p} | {_mean_std(pf['steps'])} / {_mean_std(pf['waits'])} | {_mean_std(seen[p]['steps'])} / "
            f"{_mean_std(seen[p]['waits'])} |"
        )
    kept = mr["controls"][tf]["other_music"].get("own_music_kept", 0)
    lines += [
        "",
        f"Dances whose type had no other track to lend its music: {kept} (they kept their own, a difference of 0).",
    ]
    types = sorted(mr["by_type"][tf])
    lines += [
        "",
        "Teacher-forced per dance type (pooled held-out dances of the type):",
        "",
        f"| type | dances | {m}: BLEU-4 with waits / steps only | {m}: top-1 accuracy | "
        f"{f}: BLEU-4 with waits / steps only | {f}: top-1 accuracy |",
        "|---|---|---|---|---|---|",
    ]
    for dt in types:
        a, b = mr["by_type"][tf][dt], fr["by_type"][tf][dt]
        lines.append(
            f"| {dt} | {a['dances']} | {a['bleu4_waits']:.3f} / {a['bleu4']:.3f} | {a['accuracy']:.3f} | "
            f"{b['bleu4_waits']:.3f} / {b['bleu4']:.3f} | {b['accuracy']:.3f} |"
        )
    lines += [
        "",
        "Timing and repetition of the free dances (own music) per type, the expert's figure in brackets: start and end "
        "error = median |generated - expert's| [beats] (end: the beat after the last step); length ratio = median "
        "generated / expert beats; downbeat share = onsets on bar position 0; bar phase distance = total variation "
        "distance of the onsets' bar-position histograms (0 = the expert's, 1 = disjoint); edit rate = Levenshtein "
        "distance of the steps / the expert's steps (corpus); distinct 4-grams = median share of a dance's 4-grams "
        "that are distinct; longest loop = median steps of the longest stretch repeating a cycle of 1-8 steps at least "
        "twice (max over the dances after the slash):",
        "",
        "| model | type | dances | start error | end error | length ratio | downbeat share | bar phase distance | "
        "edit rate | distinct 4-grams | longest loop |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in ((m, mr), (f, fr)):
        for dt, v in r["timing"]["free"].items():
            lines.append(
                f"| {name} | {dt} | {v['dances']} | {v['start_error_beats']:.1f} | {v['end_error_beats']:.1f} | "
                f"{v['length_ratio']:.2f} | {v['downbeat_share'][0]:.2f} ({v['downbeat_share'][1]:.2f}) | "
                f"{v['bar_phase_distance']:.2f} | {v['edit_rate']:.2f} | "
                f"{v['distinct4_share'][0]:.2f} ({v['distinct4_share'][1]:.2f}) | "
                f"{v['longest_loop'][0]:.0f} / {v['longest_loop_max'][0]} "
                f"({v['longest_loop'][1]:.0f} / {v['longest_loop_max'][1]}) |"
            )
    lines += ["", paper_sentence(res), ""]
    return "\n".join([BEGIN, *lines, END])


def music_sentence(res: dict) -> str:
    """What the controls say, protocol by protocol: where an interval of "model minus control" excludes 0."""
    m, f = res["model"], res["floor"]
    ctl = res[m]["controls"]

    def where(name: str, form: str, sign: int) -> list[str]:
        return [p for p in PROTOCOLS if sign * ctl[p][name][form]["diff_ci95"][0 if sign > 0 else 1] > 0]

    parts = []
    for name, what in (("other_music", "another track's music"), ("no_music", "no music"), ("ngram", f"the {f}")):
        up = sorted(set(where(name, "steps", 1) + where(name, "waits", 1)))
        down = sorted(set(where(name, "steps", -1) + where(name, "waits", -1)))
        parts.append(
            f"against {what}, {m} is ahead beyond its interval in "
            + (", ".join(up) if up else "no protocol")
            + (f" and behind in {', '.join(down)}" if down else "")
        )
    big = max(
        (
            (ctl[p][c][form]["diff"], p, c, form)
            for p in PROTOCOLS
            for c in ("other_music", "no_music")
            for form in ("steps", "waits")
        ),
        key=lambda x: abs(x[0]),
    )
    return (
        "In short: " + "; ".join(parts) + " (BLEU-4 in either form). Where an interval holds 0 the held-out dances "
        f"cannot tell the two apart. The largest difference the music makes is {big[0]:+.3f} ({big[1]}, minus "
        f"{big[2].replace('_', ' ')}, {'steps only' if big[3] == 'steps' else 'with waits'})."
    )


def paper_sentence(res: dict) -> str:
    """Which row the paper's Table 1 most likely corresponds to, from the figures measured (its wording follows
    them: which rows come near the paper's figure, held out and on seen tracks)."""
    m = res["model"]
    r, seen = res[m], res["seen"]
    tf = "teacher_forced"
    rows = {
        f"{p}, {form}": r[key][p]
        for p in PROTOCOLS
        for form, key in (("steps only", "bleu4"), ("with waits", "bleu4_waits"))
    }
    best = min(rows, key=lambda k: abs(rows[k] - PAPER_BLEU4))
    t = r["by_type"][tf].get("T")
    free_best = max([r["bleu4_waits"]["free"], r["bleu4"]["free"], *r["per_fold"]["free"]["waits"]])
    free_best = max([free_best, *r["per_fold"]["free"]["steps"]])
    tango = f"; the held-out Tangos alone {t['bleu4_waits']:.3f} ({t['dances']} dances)" if t else ""
    leak = {p: (float(np.mean(seen[p]["waits"])), float(np.mean(seen[p]["steps"]))) for p in SEEN_PROTOCOLS}
    near = 0.1  # within this of the paper's figure counts as its range
    reach = {p: max(leak[p]) >= PAPER_BLEU4 - near for p in SEEN_PROTOCOLS}
    verdict = (
        "so the paper's figure most likely comes from teacher-forced scoring on dances whose tracks (or whose "
        "dances) were also in training, or on a test set rich in Tangos; free generation does not reach it even on "
        "seen tracks"
        if reach[tf] and not reach["free"]
        else "so a leak between training and test alone would explain the paper's figure"
        if reach["free"]
        else "so neither teacher forcing nor a leak alone explains the paper's figure on this release"
    )
    return (
        f"**The paper's Table 1** (ChoreoNet BLEU-4 {PAPER_BLEU4}, with waits, 5 held-out pieces of its own 62-piece "
        f"set, the model generating from the music) is nearest the *{best}* row here ({rows[best]:.3f}"
        + ("" if best == "teacher_forced, with waits" else f"; teacher-forced with waits {r['bleu4_waits'][tf]:.3f}")
        + f" {_ci(r['ci95_waits'][tf])}{tango}). Free "
        f"generation, the setting the paper describes, scores {r['bleu4_waits']['free']:.3f} with waits and at best "
        f"{free_best:.3f} on any fold in either form. Scored on the tracks they trained on, the same runs reach "
        f"{leak['free'][0]:.3f} free and {leak[tf][0]:.3f} teacher-forced (with waits; {leak[tf][1]:.3f} steps "
        f"only), {verdict}. Teacher forcing gives each step the expert's history and a seen dance's next step is "
        "known to the grammar; NIL waits before the start match NIL for NIL; Tangos repeat their chains. The row "
        "comparable with the paper's is therefore teacher-forced, and on held-out tracks it is "
        + ("well below" if r["bleu4_waits"][tf] < PAPER_BLEU4 - near else "near")
        + f" {PAPER_BLEU4}."
    )


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", required=True, help="the dataset the k-fold ran on")
    p.add_argument("--runs", required=True, help="the crossval output folder (RUNS/<model>/fold<k>)")
    p.add_argument("--model", default="choreonet")
    p.add_argument("--floor", default="ngram")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resamples", type=int, default=1000)
    p.add_argument("--out", default=str(REPO / "RESULTS.md"))
    p.add_argument("--json", help="also write every figure here")
    a = p.parse_args()
    torch.set_num_threads(1)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    ds = Dataset.open(a.dataset)
    res = figures(ds, Path(a.runs), a.model, a.floor, a.seed, a.resamples, lambda m: print(m, file=sys.stderr))
    seconds = time.perf_counter() - t0
    machine = (
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, 1 thread, torch {torch.__version__}, CPU only; "
        f"load average (1 min) {load0:.1f} at the start and {os.getloadavg()[0]:.1f} at the end"
    )
    cmd = (
        f"python benchmarks/results_protocols.py --dataset {a.dataset} --runs {a.runs} --model {a.model} "
        f"--floor {a.floor} --seed {a.seed} --resamples {a.resamples}"
    )
    out = Path(a.out)
    text = out.read_text() if out.exists() else ""
    out.write_text(replace_section(text, section(res, cmd, machine, seconds, a.seed, a.resamples), "results_protocols"))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    print(f"{out}: the protocols section written ({seconds:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
