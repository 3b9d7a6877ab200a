"""Train and score every CAU model on the real release with the k-fold protocol; writes RESULTS.md (never edit it by
hand).

The protocol is :mod:`choreo.baselines.cau.protocol` (the same as ``choreo crossval cau``):
5 folds over the tracks with music, stratified by dance type, every model, the
fold assignment saved; plus the single seeded split for comparison, the
ablations, timings (one fold, the whole k-fold, generation for a 4-minute song
once features exist) and the issue's targets stated as met or not.
RESULTS.md is rewritten after each model, so an interrupted run leaves what it finished.

Run: python benchmarks/results_cau.py [--dataset DS] [--work DIR] [--folds 5] [--seed 0] [--out RESULTS.md]
(without --dataset the release in ../shared/choreonet is imported and its features computed first).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import music_signal  # noqa: E402  (benchmarks/ is on sys.path when this script runs)
import numpy as np
import torch

from choreo.baselines.cau.choreonet import ModelConfig
from choreo.baselines.cau.data import build_vocabulary, load_corpus
from choreo.baselines.cau.generate import DEFAULT_METHOD, MBR_SAMPLES, generate, mbr_signature
from choreo.baselines.cau.metrics import dance_metrics
from choreo.baselines.cau.protocol import MODES, Crossval, Variant, crossval, outcome
from choreo.baselines.cau.report import crossval_table, per_type_table
from choreo.baselines.cau.train import TrainConfig, train
from choreo.dataset.store import Dataset

REPO = Path(__file__).resolve().parents[1]
SRC = REPO.parent / "shared" / "choreonet"
PAPER = {"choreonet": 0.704, "nonrecurrent": 0.539, "onetoone": 0.0823}
ALONE = "choreonet, network alone"
NO_MUSIC = "choreonet without music"
ENSEMBLE = "choreonet, ensemble of 3"  # three ChoreoNets from seeds 0, 1, 2; decoded by the mean of their probabilities


def ensemble(name: str) -> str:
    return f"{name}, ensemble of 3"


MBR = {"method": "mbr"}  # the same runs decoded by minimum Bayes risk (see choreo.baselines.cau.generate)


def mbr(name: str) -> str:
    return f"{name}, MBR"


def variants(epochs: int, patience: int) -> list[Variant]:
    tc = lambda m: TrainConfig(model=m, epochs=epochs, patience=patience)  # noqa: E731
    return [
        Variant("ngram", tc("ngram"), alternatives={mbr("ngram"): MBR}),
        Variant("choreonet", tc("choreonet"), alternatives={ALONE: {"lm_weight": 0.0}, mbr("choreonet"): MBR}),
        Variant(ENSEMBLE, tc("choreonet"), ModelConfig(members=3), alternatives={mbr(ENSEMBLE): MBR}),
        Variant(NO_MUSIC, tc("choreonet"), ModelConfig(use_music=False), alternatives={mbr(NO_MUSIC): MBR}),
        Variant("nonrecurrent", tc("nonrecurrent"), alternatives={mbr("nonrecurrent"): MBR}),
        Variant("onetoone", tc("onetoone"), alternatives={mbr("onetoone"): MBR}),
        # the paper's ordering compared at equal footing: the two ablations as ensembles of 3 too
        Variant(
            ensemble("nonrecurrent"),
            tc("nonrecurrent"),
            ModelConfig(members=3),
            alternatives={mbr(ensemble("nonrecurrent")): MBR},
        ),
        Variant(
            ensemble("onetoone"), tc("onetoone"), ModelConfig(members=3), alternatives={mbr(ensemble("onetoone")): MBR}
        ),
    ]


def seeded_split(
    ds: Dataset, seed: int, epochs: int, patience: int, work: Path, reuse: bool
) -> list[tuple[str, str, dict, list[str]]]:
    """The single split by seed (5 held-out tracks): ChoreoNet and the n-gram, every mode (runs kept in
    ``work``/split)."""
    from choreo.baselines.cau.train import load_run, save_run

    corpus = load_corpus(ds, build_vocabulary(ds), include=())
    rows = []
    for m in ("ngram", "choreonet"):
        tc = TrainConfig(model=m, seed=seed, epochs=epochs, patience=patience, n_test=5)
        where = work / "split" / m
        if reuse and (where / "run.json").is_file() and asdict(load_run(where).train_config) == asdict(tc):
            run = load_run(where)
            test = [d for d in corpus[0] if d.has_music and d.track_id in set(run.split.test)]
        else:
            run, test = train(ds, tc, corpus=corpus)
            save_run(run, where)
        for method in ("greedy", "mbr"):
            for mode in MODES:
                met, _ = dance_metrics([outcome(run, d, corpus[1][d.track_id], mode, method)[0] for d in test])
                rows.append((m if method == "greedy" else mbr(m), mode, met.row(), run.split.test))
    return rows


def generation_time(ds: Dataset, res_dir: Path, name: str = "choreonet") -> dict:
    """What ``choreo predict`` costs once features exist, for the longest track (free mode): the default decoding
    (MBR) on a freshly loaded run (its first call pays for the n-gram's tables) and its best of 3, and greedy's
    best of 3 [ms]; with the track and its length [s]."""
    from choreo.baselines.cau.train import load_run

    run = load_run(res_dir / name / "fold0")
    _, music, _ = load_corpus(ds, run.vocab)
    tid = max(music, key=lambda t: music[t].duration_s)
    m = music[tid]

    def timed(method: str) -> float:
        t = time.perf_counter()
        generate(run.model, run.vocab, m, tid.split("-")[0], method=method, **run.decoding())
        return (time.perf_counter() - t) * 1000

    first = timed(DEFAULT_METHOD)
    return {
        "track": tid,
        "music_s": m.duration_s,
        "method": DEFAULT_METHOD,
        "first_ms": first,
        "best_ms": min([first] + [timed(DEFAULT_METHOD) for _ in range(2)]),
        "greedy_ms": min(timed("greedy") for _ in range(3)),
    }


def _fmt(x: float) -> str:
    return f"{x:.3f}"


def write_results(
    path: Path,
    a,
    res: Crossval,
    done: list[str],
    pending: list[str],
    timings: dict,
    split_rows,
    gen,
    example: str,
    partial_folds: dict[str, list[int]] | None = None,
    signal: list[list[str]] | None = None,
    ceiling: dict | None = None,
) -> None:
    names = [n for n in done]
    partial_folds = partial_folds or {}
    lines = (
        [
            "# CAU prediction on the ChoreoNet release",
            "",
            f"Produced by `python benchmarks/results_cau.py --folds {a.folds} --seed {a.seed} --epochs {a.epochs} "
            f"--patience {a.patience}`; do not edit by hand."
            + (f" Still to run when this was written: {', '.join(pending)}." if pending else ""),
            f"Machine: {platform.machine()}, {os.cpu_count()} cores, {torch.get_num_threads()} threads, torch "
            f"{torch.__version__}, CPU only; load average (1 min) {a.load_start:.1f} when this run started and "
            f"{os.getloadavg()[0]:.1f} when this file was written.",
            "",
            "The whole file, with the marked sections below and after the k-fold, comes from one command: "
            "`python benchmarks/results_all.py --work DIR` (a few hours on 2 cores); each section names the command "
            "and time of its own part.",
            "",
            "## Protocol",
            "",
            f"{a.folds}-fold cross-validation over the {len(res.folds)} tracks with music, stratified by dance type, "
            f"seed {a.seed} "
            "(assignment in `crossval/folds.json` of the `--work` folder, with every fold's run). "
            "Each fold trains on the other folds (validation tracks "
            "for early stopping and the "
            "n-gram fusion weight come from those); the 10 dances whose music is absent always train (the decoder and "
            "the n-gram). "
            "**The floor** (`ngram`): a 4-gram per dance type (interpolated Kneser-Ney, so shorter contexts take over "
            "where a longer one "
            "was never seen) trained on every annotated dance outside the held-out tracks, the validation tracks and "
            "the dances without "
            "audio included, as it makes no choice on them; inside ChoreoNet's fusion the n-gram sees the training "
            "tracks only, since "
            "the fusion weight is chosen on the validation tracks. "
            "Held-out tracks are never used for training, early stopping or any choice. Greedy decoding; in a bounded "
            "dance the step "
            "that would be the last also scores the type's n-gram ending the dance after it. "
            f"Rows marked *MBR*: the same runs decoded by minimum Bayes risk: the greedy dance and {MBR_SAMPLES} "
            "dances sampled at temperature 1 (seeds 0, 1, ...) under the same bounds, keeping the one with the "
            "highest mean sentence BLEU-4 of its steps against the others "
            f"(`{mbr_signature()}`); it looks at no reference. MBR is the decoding `choreo predict`, "
            "`choreo synthesize` and the annotator's model draft use by default, since it scores higher than greedy "
            "here; the floor stays the n-gram decoded greedily.",
            "",
            "Bounds of a generated dance: **free** = the model picks start and end (the paper's setting); **span** = "
            "the expert's start and "
            "end beat are given (the annotator's \"dance from here to here\"); **steps** = the expert's start and "
            "number of steps "
            "(the music-blind floor's setting: equal length, grammar against grammar).",
            "",
            f"BLEU: sacrebleu corpus BLEU-n on 0..1, `{res.signature}` (BLEU-n = `max_ngram_order=n`), one reference "
            "per dance; "
            "*steps only* = NILs removed on both sides, *with waits* = a NIL per grid beat before the start (the "
            "paper's sequences). "
            "Per fold a corpus score over its held-out dances; mean ± std over folds. Start error: median |start beat "
            "- expert's|; "
            "length ratio: median generated beats / expert beats.",
            "",
            "## Models, k-fold (the ablation)",
            "",
            "Every variant on the same held-out folds. Not a headline: picking the best row here would be a choice "
            "made on the test folds; the headline above chose its decoding on each fold's training side.",
            "",
            crossval_table(res, names),
            "",
        ]
        + [
            f"**{n}: folds {', '.join(map(str, f))} of {a.folds} only** (its run was stopped for time; its mean ± std "
            "is over these folds, "
            f"to be compared with the other models' same folds in the per-fold log)."
            for n, f in partial_folds.items()
        ]
        + [
            "",
            "## BLEU-4 steps only per dance type (all folds' held-out dances pooled; dances in brackets)",
            "",
            "Expert's number of steps (*steps*):",
            "",
            per_type_table(res, names, "steps"),
            "",
            "Expert's span (*span*):",
            "",
            per_type_table(res, names, "span"),
            "",
            "Free:",
            "",
            per_type_table(res, names, "free"),
            "",
        ]
    )
    if "choreonet" in done and "ngram" in done:
        lines += [
            "## Ablations (k-fold, BLEU-4 steps only, mean ± std)",
            "",
            "| variant | steps | span | free | free: start error [beats] | free: length ratio |",
            "|---|---|---|---|---|---|",
        ]
        for n in [
            "choreonet",
            ALONE,
            NO_MUSIC,
            ENSEMBLE,
            "ngram",
            mbr("choreonet"),
            mbr(NO_MUSIC),
            mbr(ENSEMBLE),
            mbr("ngram"),
        ]:
            if n in names:
                c = [
                    f"{res.summary(n, m, 'bleu4_steps')[0]:.3f} ± {res.summary(n, m, 'bleu4_steps')[1]:.3f}"
                    for m in ("steps", "span", "free")
                ]
                lines.append(
                    f"| {n} | " + " | ".join(c) + f" | {res.summary(n, 'free', 'start_error_beats')[0]:.1f} | "
                    f"{res.summary(n, 'free', 'length_ratio')[0]:.2f} |"
                )
        for n, folds in partial_folds.items():

            def on(v: str, mode: str) -> str:
                x = [
                    r.metrics["bleu4_steps"]
                    for r in res.results
                    if r.variant == v and r.mode == mode and r.fold in folds
                ]
                return f"{np.mean(x):.3f}" if x else "-"

            lines += [
                "",
                f"On the folds {n} has ({', '.join(map(str, folds))}), mean BLEU-4 steps only, steps / span / free:",
                "",
            ]
            lines += [
                f"- {v}: {on(v, 'steps')} / {on(v, 'span')} / {on(v, 'free')}"
                for v in ["choreonet", ALONE, n, "ngram"]
                if v in names
            ]
        lines += [
            "",
            f"*{ALONE}*: the same runs decoded without the n-gram (fusion weight 0); *{NO_MUSIC}*: trained and "
            "decoded with m_t = 0 "
            "(the start head then sees only the beats' bar positions and index and the type, the end head bar "
            "positions, the type, how much music is left and the type's length prior); "
            f"*{ENSEMBLE}*: three ChoreoNets trained alone from seeds 0, 1 and 2 on the same fold, every decision "
            "(start, end, next step) taken on the mean of their probabilities, the fusion weight chosen for the "
            "ensemble on the validation tracks (`choreo train cau --members 3`).",
            "",
        ]
    if signal:
        lines += (
            [
                "## Does the music tell which figure comes next? (`benchmarks/music_signal.py`)",
                "",
                "A log-linear reranker on top of the floor's n-gram (n-gram scores cross-fitted over 5 inner folds of "
                "the training side), "
                "with the step's place in the dance and optionally music features at the step (bar position, beat, "
                "onset and downbeat "
                "activations, chroma change); the expert's number of steps, greedy, the same folds. Every penalty is "
                "shown: the best is an "
                "upper bound, since picking it looked at the held-out dances.",
                "",
            ]
            + signal[0]
            + [
                "",
                "Repeated music, repeated figure: for each step, the earlier step of the same dance with the most "
                "similar music "
                f"over the next {music_signal.WINDOW_BEATS} beats; the share where the expert danced the same CAU, by "
                "similarity quartile:",
                "",
            ]
            + signal[1]
            + [""]
        )
        if len(signal) > 2:
            lines += (
                [
                    "How far back does the grammar reach? The floor's n-gram at other orders, the same folds and "
                    "setting (the expert's start and number of steps, greedy). ChoreoNet and the non-recurrent model "
                    "both read the embeddings of the last three steps, and the non-recurrent model's CNN sees those of "
                    "the last five steps; "
                    "what the GRU adds is a memory further back. Where the n-gram stops gaining from a longer "
                    "context, that memory has nothing more to learn from these dances, and the paper's ordering "
                    "(ChoreoNet ahead of the non-recurrent model) need not appear:",
                    "",
                ]
                + signal[2]
                + [""]
            )
        if len(signal) > 3:
            lines += (
                [
                    "What do the training dances leave reachable? For each fold, the share of the held-out dances' "
                    "n-grams of steps that occur in some training dance of their type (every dance outside the fold's "
                    "held-out tracks, as for the floor). A dance of the expert's length whose correct n-grams all "
                    "occur in training has a clipped n-gram precision of at most that share, so their geometric mean "
                    "is a BLEU-4 ceiling for a model recombining figure sequences it has seen (`seen_ngram_ceiling` "
                    "in `choreo.baselines.cau.metrics`); passing it takes 4-grams no training dance holds. The oracle "
                    "picks, for each held-out dance, the one training dance of its type (cut to the expert's number "
                    "of steps) with the best sentence BLEU-4 against it: the best retrieving a whole annotated dance "
                    "could do. Both look at the held-out dances; no model can. How much the folds differ in what "
                    "they leave reachable is also why the unpaired fold std is large beside any model's margin: the "
                    "paired rows of the targets compare models on the same held-out dances.",
                    "",
                ]
                + signal[3]
                + [""]
            )
    if split_rows:
        lines += [
            "## The single seeded split (for comparison)",
            "",
            f"Seed {a.seed}, 5 held-out tracks: {', '.join(split_rows[0][3])}.",
            "",
            "| model | bounds | BLEU-4 steps only | BLEU-4 with waits | start error | length ratio |",
            "|---|---|---|---|---|---|",
        ]
        for m, mode, r, _ in split_rows:
            lines.append(
                f"| {m} | {mode} | {_fmt(r['bleu4_steps'])} | {_fmt(r['bleu4_waits'])} | {r['start_error_beats']:.1f} "
                f"| {r['length_ratio']:.2f} |"
            )
        lines.append("")
    if timings:
        lines += [
            "## Timings",
            "",
            "| model | one fold (mean) [s] | whole k-fold [s] | best epoch (mean) | trained by this run |",
            "|---|---|---|---|---|",
        ]
        for n, t in timings.items():
            lines.append(
                f"| {n} | {t['fold_s']:.0f} | {t['total_s']:.0f} | {t['best_epoch']:.0f} | "
                f"{'yes' if t.get('trained_here', True) else 'no'} |"
            )
        lines += [
            "",
            "Runs loaded from an earlier run (*no*) keep the training time measured when they were trained, under "
            "whatever load the machine had then.",
            "",
        ]
        for label, g in (("ChoreoNet", gen), ("ChoreoNet ensemble of 3", (gen or {}).get("ensemble"))):
            if g and "track" in g:
                lines += [
                    f"Generation once features exist ({label} fold 0, free mode, {g['track']}, {g['music_s']:.0f} s "
                    f"of music): {g['method']} (the default) {g['first_ms']:.0f} ms on a freshly loaded run, "
                    f"{g['best_ms']:.0f} ms best of 3; greedy {g['greedy_ms']:.0f} ms best of 3.",
                    "",
                ]
    lines += targets(res, names, timings, gen, ceiling)
    if example:
        lines += ["## What a choreographer gets", "", example, ""]
    lines += [
        "The paper's figures (BLEU-4 0.704, 0.539, 0.0823) are on its own 5 held-out pieces of a 62-piece set, with "
        "waits; "
        "this copy of the release lacks those pieces, so the numbers here are on k-fold held-out tracks instead."
    ]
    path.write_text(keep_sections(path, "\n".join(lines) + "\n"))


def keep_sections(path: Path, text: str) -> str:
    """``text`` with the marked sections of the file at ``path`` kept: the other benchmarks/results_*.py scripts write
    them (the headline after the title, the others at the end), and this script must not drop them."""
    sys.path.insert(0, str(REPO / "benchmarks"))
    from sections import SECTION

    old = path.read_text() if path.exists() else ""
    found = {m.group(1): m.group(0) for m in SECTION.finditer(old)}
    head = found.pop("results_headline", None)
    if head:
        title, _, rest = text.partition("\n## ")
        text = f"{title}{head}\n\n## {rest}"
    return text.rstrip("\n") + "".join(f"\n\n{v}" for v in found.values()) + "\n"


def targets(res: Crossval, names: list[str], timings: dict, gen, ceiling: dict | None = None) -> list[str]:
    out = ["## Targets", "", "| target | measured | met |", "|---|---|---|"]

    def row(what: str, measured: str, ok: bool | None) -> None:
        out.append(f"| {what} | {measured} | {'yes' if ok else 'no' if ok is not None else '-'} |")

    for name, how in (("choreonet", "greedy"), (mbr("choreonet"), "MBR, the default")):
        if name not in names:
            continue
        ne = min(r.metrics["nonempty_share"] for r in res.results if r.variant == name and r.mode == "free")
        row(
            f"no empty dances (free, every held-out dance gets CAUs; {how})",
            f"lowest fold share with a CAU: {ne:.2f}",
            ne == 1.0,
        )
        st = float(np.median([abs(o.hyp_start_beat - o.ref_start_beat) for o in res.outcomes[name]["free"]]))
        row(f"start within 2 beats of the expert's, median (free; {how})", f"{st:.1f} beats", st <= 2)
        lr = float(np.median([o.hyp_beats / max(o.ref_beats, 1) for o in res.outcomes[name]["free"]]))
        row(f"length ratio within 0.8-1.25, median (free; {how})", f"{lr:.2f}", 0.8 <= lr <= 1.25)
    if "choreonet" in names and "ngram" in names:
        n, ns = res.summary("ngram", "steps", "bleu4_steps")
        types = sorted(res.per_type["ngram"]["steps"])
        forms = (
            ("choreonet", "ChoreoNet", "greedy"),
            (mbr("choreonet"), "ChoreoNet MBR", "MBR"),
            (ENSEMBLE, "ChoreoNet ensemble of 3", "greedy"),
            (mbr(ENSEMBLE), "ChoreoNet ensemble of 3, MBR", "MBR"),
        )
        for name, label, how in forms:
            if name not in names:
                continue
            c, cs = res.summary(name, "steps", "bleu4_steps")
            row(
                f"{label} beats the floor (the n-gram, greedy) on BLEU-4 steps only by more than the fold std "
                "(expert's number of steps)",
                f"{c:.3f} ± {cs:.3f} vs {n:.3f} ± {ns:.3f} (margin {c - n:+.3f})",
                c - n > max(cs, ns),
            )
            wins = [
                dt
                for dt in types
                if res.per_type[name]["steps"][dt]["bleu4_steps"] > res.per_type["ngram"]["steps"][dt]["bleu4_steps"]
            ]
            row(
                f"... {label} against the floor on every dance type (steps)",
                f"better on {', '.join(wins) or 'none'} of {', '.join(types)}",
                len(wins) == len(types),
            )
            d = paired(res, name, "ngram", "steps")
            row(
                f"(paired view: {label} - n-gram greedy per fold, same held-out dances)",
                f"{np.mean(d):+.3f} ± {np.std(d):.3f}; ahead on {sum(x > 0 for x in d)} of {len(d)} folds",
                None if not d else bool(min(d) > 0),
            )
        cm, nm = mbr("choreonet"), mbr("ngram")
        for a, label in ((cm, "ChoreoNet MBR"), (mbr(ENSEMBLE), "ChoreoNet ensemble of 3, MBR")):
            if a in names and nm in names:
                d3 = paired(res, a, nm, "steps")
                row(
                    f"same decoding on both sides: {label} - n-gram MBR per fold (steps)",
                    f"{np.mean(d3):+.3f} ± {np.std(d3):.3f}; ahead on {sum(x > 0 for x in d3)} of {len(d3)} folds",
                    None if not d3 else bool(min(d3) > 0),
                )
        if cm in names and mbr(NO_MUSIC) in names:
            d4 = paired(res, cm, mbr(NO_MUSIC), "steps")
            row(
                "the music's share: ChoreoNet MBR - ChoreoNet without music MBR per fold (steps)",
                f"{np.mean(d4):+.3f} ± {np.std(d4):.3f}; ahead on {sum(x > 0 for x in d4)} of {len(d4)} folds",
                None if not d4 else bool(min(d4) > 0),
            )
        best_name = max(
            (x for x in ("choreonet", cm, ENSEMBLE, mbr(ENSEMBLE)) if x in names),
            key=lambda x: max(res.summary(x, m, "bleu4_steps")[0] for m in MODES),
        )
        best = max(res.summary(best_name, m, "bleu4_steps")[0] for m in MODES)
        row(
            "BLEU-4 steps only >= 0.5 (first bar; the paper's 0.704 the goal)",
            f"best: {best:.3f} ({best_name})"
            + (
                f"; on the same folds, picking the best whole training dance for each held-out dance (an oracle) "
                f"scores {ceiling['oracle'][0]:.3f}, and recombining only seen n-grams at most "
                f"{ceiling['ceiling'][0]:.3f}"
                if ceiling
                else ""
            ),
            best >= 0.5,
        )
    for how, name in (
        ("greedy", lambda x: x),
        ("MBR", mbr),
        ("ensembles of 3, greedy", ensemble),
        ("ensembles of 3, MBR", lambda x: mbr(ensemble(x))),
    ):
        trio = [name(x) for x in ("choreonet", "nonrecurrent", "onetoone")]
        if set(trio) <= set(names):
            v = {n: res.summary(n, "steps", "bleu4_steps")[0] for n in trio}
            row(
                f"ChoreoNet > non-recurrent > one-to-one (steps, {how})",
                ", ".join(f"{k} {x:.3f}" for k, x in v.items()),
                v[trio[0]] > v[trio[1]] > v[trio[2]],
            )
    for name in ("choreonet", ENSEMBLE):
        if name in timings:
            t = timings[name]
            row(
                f"k-fold training of {name} < 30 min on 2 cores; one fold < 6 min",
                f"{t['total_s'] / 60:.1f} min; one fold {t['fold_s'] / 60:.1f} min",
                t["total_s"] < 1800 and t["fold_s"] < 360,
            )
    for label, g in (("", gen), (" (ChoreoNet ensemble of 3)", (gen or {}).get("ensemble"))):
        if g and "track" in g:
            row(
                f"prediction for a 4-minute song < 1 s once features exist{label} (the default decoding, "
                f"{g['method']}, on a freshly loaded run)",
                f"{g['first_ms']:.0f} ms ({g['music_s']:.0f} s of music); greedy {g['greedy_ms']:.0f} ms",
                g["first_ms"] < 1000,
            )
    return out + [""]


def paired(res: Crossval, a: str, b: str, mode: str, key: str = "bleu4_steps") -> list[float]:
    """Per-fold differences a - b (both scored on the same held-out dances of each fold)."""
    fa = {r.fold: r.metrics[key] for r in res.results if r.variant == a and r.mode == mode}
    fb = {r.fold: r.metrics[key] for r in res.results if r.variant == b and r.mode == mode}
    return [fa[k] - fb[k] for k in sorted(fa) if k in fb]


def example_dance(res_dir: Path, res: Crossval) -> str:
    """One held-out Waltz as ChoreoNet generated it (free), by the default decoding (MBR) and greedily, beside the
    expert's."""
    for k in range(10):
        p = res_dir / "choreonet" / f"fold{k}" / "generated.json"
        if not p.exists():
            break
        made = json.loads(p.read_text())
        for g in made:
            if g["variant"] == "choreonet" and g["mode"] == "free" and g["track"].startswith("W-"):
                o = next(
                    o for o in res.outcomes["choreonet"]["free"] if o.hyp_with_waits[o.hyp_start_beat :] == g["steps"]
                )
                m = next(
                    (
                        x
                        for x in made
                        if x["variant"] == mbr("choreonet") and x["mode"] == "free" and x["dance"] == g["dance"]
                    ),
                    None,
                )
                lines = [
                    f"Held-out {g['dance']} (fold {k}), free; the expert starts on beat {o.ref_start_beat} and "
                    f"dances {o.ref_beats} beats.",
                    "",
                ]
                for how, x in (("MBR (the default)", m), ("greedy", g)):
                    if x is not None:
                        lines.append(
                            f"    {how}: starts on beat {x['start_beat']}, {sum(x['n_beats'])} beats: "
                            + " ".join(x["steps"])
                        )
                lines.append(f"    expert: {' '.join(t for t in o.ref_with_waits if t != 'NIL')}")
                return "\n".join(lines)
    return ""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--dataset", help="a dataset with features (default: import the release and compute them)")
    ap.add_argument("--work", help="where runs, folds and generated dances go (default: a temporary folder)")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--epochs", type=int, default=100)
    ap.add_argument("--patience", type=int, default=12)
    ap.add_argument("--models", nargs="+", help="only these variants (names as in the table)")
    ap.add_argument(
        "--reuse",
        action="store_true",
        help="load the runs an earlier run left in --work instead of training them again",
    )
    ap.add_argument(
        "--reuse-only",
        nargs="*",
        metavar="MODEL",
        help="with --reuse: leave out folds without a saved run (the table says which); with names, only for those "
        "variants",
    )
    ap.add_argument("--out", default=str(REPO / "RESULTS.md"))
    ap.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="train the folds on a Dask cluster: tcp://HOST:8786 or local:N (see README)",
    )
    a = ap.parse_args()
    a.load_start = os.getloadavg()[0]
    map_folds = map
    if a.cluster:
        import atexit

        from choreo.baselines.cau.remote import fold_mapper
        from choreo.dataset.cluster import Cluster, ClusterError

        try:
            cluster = Cluster(a.cluster).connect()
        except ClusterError as exc:
            ap.error(str(exc))
        atexit.register(cluster.close)
        print(cluster.banner("train the folds"), file=sys.stderr)
        map_folds = fold_mapper(cluster)
    tmp = tempfile.TemporaryDirectory()
    a.work = a.work or tmp.name
    work = Path(a.work)
    if a.dataset:
        ds = Dataset.open(a.dataset)
    else:
        from choreo.dataset.music.pipeline import run_features
        from choreo.dataset.recipes.choreonet import import_release

        t = time.perf_counter()
        ds = Dataset.open(import_release(SRC, work / "ds").dataset)
        run_features(ds, workers=2)
        print(f"release imported and features computed in {time.perf_counter() - t:.0f} s", flush=True)
    vs = [v for v in variants(a.epochs, a.patience) if not a.models or v.name in a.models]
    only_saved = lambda name: a.reuse_only is not None and (not a.reuse_only or name in a.reuse_only)  # noqa: E731
    res, done, timings, gen, split_rows = None, [], {}, None, []
    partial_folds: dict[str, list[int]] = {}
    left_out: list[str] = []
    for i, v in enumerate(vs):
        saved = [(work / "crossval" / v.name / f"fold{k}" / "run.json").is_file() for k in range(a.folds)]
        t = time.perf_counter()
        r = crossval(
            ds,
            [v],
            n_folds=a.folds,
            seed=a.seed,
            out=work / "crossval",
            log=lambda m: print(m, flush=True),
            reuse=a.reuse,
            map_folds=map_folds,
            train_missing=not only_saved(v.name),
        )
        total = time.perf_counter() - t
        got = sorted({x.fold for x in r.results if x.variant == v.name})
        if not got:
            print(f"{v.name}: no saved run, left out", flush=True)
            left_out.append(v.name)
            continue
        if len(got) < a.folds:
            partial_folds[v.name] = got
        fr = [x for x in r.results if x.variant == v.name and x.mode == "free"]
        if a.reuse:  # the runs were loaded: the k-fold's time is their training (scoring every decoding is apart)
            total = sum(x.train_s for x in fr)
        timings[v.name] = {
            "fold_s": float(np.mean([x.train_s for x in fr])),
            "total_s": total,
            "best_epoch": float(np.mean([x.best_epoch for x in fr])),
            "trained_here": not (a.reuse and all(saved)),
        }
        res = r if res is None else res.merge(r)
        done += [v.name] + list(v.alternatives)
        if v.name == "choreonet":
            gen = {**(gen or {}), **generation_time(ds, work / "crossval")}
        if v.name == ENSEMBLE:
            gen = {**(gen or {}), "ensemble": generation_time(ds, work / "crossval", ENSEMBLE)}
        write_results(
            Path(a.out),
            a,
            res,
            done,
            [x.name for x in vs[i + 1 :]] + ["the seeded split"],
            timings,
            split_rows,
            gen,
            example_dance(work / "crossval", res) if "choreonet" in done else "",
            partial_folds,
        )
        print(f"{v.name} done in {total:.0f} s; {a.out} updated", flush=True)
    split_rows = seeded_split(ds, a.seed, a.epochs, a.patience, work, a.reuse)
    signal = [
        music_signal.reranker_table(ds, a.folds, a.seed),
        music_signal.repetition_table(ds),
        music_signal.context_table(ds, a.folds, a.seed),
    ]
    ceiling = music_signal.ceiling_figures(ds, a.folds, a.seed)
    signal.append(music_signal.ceiling_table(ceiling))
    write_results(
        Path(a.out),
        a,
        res,
        done,
        left_out,
        timings,
        split_rows,
        gen,
        example_dance(work / "crossval", res) if "choreonet" in done else "",
        partial_folds,
        signal,
        ceiling,
    )
    (work / "timings.json").write_text(
        json.dumps({"timings": timings, "generation_ms": gen, "args": vars(a)}, indent=1, default=str)
    )
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
