"""An evaluation to trust and to compare with the paper: every protocol, music controls with paired intervals, timing.

**Protocols** (every figure names one):

* ``free``, ``span``, ``steps``: a generated dance under the bounds of :func:`choreo.baselines.cau.protocol.bounds_for`
  (the model picks start and end; the expert's span; the expert's start and number of steps);
* ``teacher_forced``: each step of the expert's dance predicted from the expert's previous steps and the music at
  the expert's grid beat of that step, the expert's start and span given (a step must fit the beats left; ending
  the dance is not a choice, the expert's goes on). The prediction is the top-scoring CAU as generation scores a
  step (:meth:`choreo.baselines.cau.generate._Context.combine`: the network fused with its n-gram, or the n-gram
  alone); the predictions, placed on the expert's beats, are scored with BLEU against the expert's steps, and
  *top-1 accuracy* is the share of steps predicted exactly. This is what a next-step objective measures.

**Music conditions**: ``own`` (the dance's track); ``other``: the music of another track of the same dance type
among the evaluated ones (drawn by ``numpy.random.default_rng(seed)`` through
:func:`choreo.baselines.cau.simulate.other_track`), beat-aligned: the dance keeps its grid beat indices, which are
read on the other track's grid and features; ``none``: m_t = 0 and the "has music" input off, as training's music
dropout shows a dance (:func:`without_music`); in free mode the start is then beat 0 and the end EOD's. A
music-blind model (the n-gram) scores the same in every condition, so its controls are left out.

**Significance**: corpus BLEU-4 over dances and "model minus control" differences with paired bootstrap 95 %
intervals (:func:`choreo.baselines.cau.metrics.paired_bootstrap`: resamples of dances, the same draws for both
sides); also model minus the n-gram floor on the same dances.

**Timing and repetition** (own music, per dance type): start error, end error [beats], length ratio, the bar
position of CAU onsets against the expert's (share on the downbeat, total variation distance of the histograms),
the edit rate (Levenshtein over steps / expert's steps), the share of distinct 4-grams and the longest loop,
each beside the expert's.

Grid beats and spans as in :mod:`choreo.baselines.cau.generate`: a step at beat ``b`` of ``n`` beats fills
``[b, b + n)``; a dance's end beat is exclusive. BLEU as in :mod:`choreo.baselines.cau.metrics`: *steps only*
(NILs removed on both sides) and *with waits* (a NIL per grid beat before the start, the paper's sequences).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from choreo.baselines.cau.data import EOD, NIL, Dance, TrackMusic, load_corpus
from choreo.baselines.cau.generate import Bounds, Generated, _Context, _network
from choreo.baselines.cau.metrics import (
    BOOTSTRAP_RESAMPLES,
    accuracy_from_statistics,
    bar_phase_distance,
    bar_phase_histogram,
    bleu4_signature,
    bleu_from_statistics,
    bleu_statistics,
    distinct_ngram_share,
    edit_rate,
    end_error_beats,
    length_ratio,
    longest_loop,
    paired_bootstrap,
    start_error_beats,
    without_waits,
)
from choreo.baselines.cau.ngram import NgramModel
from choreo.baselines.cau.protocol import outcome
from choreo.baselines.cau.simulate import other_track
from choreo.baselines.cau.train import Run, load_run
from choreo.dataset.store import Dataset, DatasetError

PROTOCOLS = ("free", "span", "steps", "teacher_forced")
CONDITIONS = ("own", "other", "none")
CONTROLS = {"other": "other_music", "none": "no_music"}  # condition -> its name in the report


@dataclass(frozen=True, kw_only=True)
class Scored:
    """One dance under one protocol and music condition, as the metrics need it."""

    dance: str
    dance_type: str
    track_id: str
    read_track: str | None  # the track whose music the run read (None: no music)
    hyp: list[str]  # the generated (or teacher-forced) steps, no waits before the start
    ref: list[str]  # the expert's steps
    hyp_start_beat: int  # where the generated dance starts (its first step's beat; also when it has none)
    hyp_onsets: list[int]  # (len(hyp),) grid beat of each step
    ref_onsets: list[int]
    hyp_end_beat: int  # exclusive
    ref_end_beat: int
    hyp_phases: list[int]  # (len(hyp),) bar position of each onset on the dance's own track (0 = downbeat)
    ref_phases: list[int]
    beats_per_bar: int
    correct: int = 0  # teacher-forced: steps predicted exactly

    @property
    def ref_start_beat(self) -> int:
        return self.ref_onsets[0]

    def hyp_with_waits(self) -> list[str]:
        return [NIL] * self.hyp_start_beat + self.hyp

    def ref_with_waits(self) -> list[str]:
        return [NIL] * self.ref_start_beat + self.ref


def without_music(model):
    """The same network reading no music: m_t = 0 and its "has music" input off (a shallow copy; the weights are
    shared). The n-gram is returned as it is."""
    if isinstance(model, NgramModel) or not getattr(model.cfg, "use_music", False):
        return model
    blind = copy.copy(model)
    blind.cfg = dataclasses.replace(model.cfg, use_music=False)
    return blind


@torch.no_grad()
def teacher_forced(run: Run, dance: Dance, music: TrackMusic, model=None) -> Generated:
    """The run's top-1 prediction of each of the expert's steps given the expert's steps before it, with the music
    (``music``) at the expert's beat of that step and the expert's span as bounds; ``model`` overrides the run's
    network (e.g. :func:`without_music`). The predictions sit on the expert's beats. As in a generated span, the
    step that fills the span also weighs how likely the type's n-gram ends a dance after it."""
    if dance.start_beat is None:
        raise ValueError(f"{dance.name}: teacher forcing needs the dance on a beat grid (its track has no music)")
    start = int(dance.start_beat)
    beats = dance.step_beats()
    bounds = Bounds(start_beat=start, end_beat=int(beats[-1]))
    dec = run.decoding()
    c = _Context(
        run.model if model is None else model,
        run.vocab,
        music,
        dance.dance_type,
        bounds,
        lm=dec.get("lm"),
        lm_weight=dec.get("lm_weight", 0.0),
    )
    eod = run.vocab.index[EOD]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a step is a few tiny products (see generate.py)
    try:
        state, preds = None, []
        for i in range(len(dance.caus)):
            hist, b = list(dance.caus[:i]), int(beats[i])
            mask, close = c.constraints(b, hist)
            mask = mask.copy()
            mask[eod] = False
            if not mask.any():  # the expert's step is shorter than any token's usual beats: the span does not bound
                mask, close = c.allowed.copy(), np.zeros(len(mask))
                mask[eod] = False
            z = None
            if c.neural:
                zz, state = _network([c], [b], [start], [hist], state)
                z = zz[0]
            logp = c.combine(z, hist, mask, close)
            preds.append(run.vocab.tokens[int(np.argmax(logp))])
    finally:
        torch.set_num_threads(threads)
    return Generated(preds, [int(x) for x in beats[:-1]], list(dance.n_beats), start, "expert")


def score_dance(
    run: Run,
    dance: Dance,
    own: TrackMusic,
    protocol: str,
    read: TrackMusic | None = None,
    blind: bool = False,
    method: str = "greedy",
    seed: int = 0,
) -> Scored:
    """``dance`` under ``protocol``, the run reading ``read`` (default: ``own``, the dance's track) or no music
    (``blind``); bar positions are read on ``own``."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; use one of {', '.join(PROTOCOLS)}")
    music = own if read is None else read
    r = run
    if blind:
        r = dataclasses.replace(run, model=without_music(run.model))
    if protocol == "teacher_forced":
        g = teacher_forced(r, dance, music)
    else:
        try:
            _, g = outcome(r, dance, music, protocol, method, seed)
        except ValueError as exc:
            raise DatasetError(f"{dance.name}: {exc}") from None
    correct = sum(a == b for a, b in zip(g.tokens, dance.caus)) if protocol == "teacher_forced" else 0
    return scored_of(dance, g, own, None if blind else music.track_id, correct)


def scored_of(dance: Dance, g: Generated, own: TrackMusic, read_track: str | None, correct: int = 0) -> Scored:
    """The generated dance ``g`` against the expert's ``dance`` (bar positions read on ``own``, the dance's track;
    ``read_track``: the music the run read, None for none)."""
    ref_on = [int(x) for x in dance.step_beats()]
    return Scored(
        dance=dance.name,
        dance_type=dance.dance_type,
        track_id=dance.track_id,
        read_track=read_track,
        hyp=list(g.tokens),
        ref=list(dance.caus),
        hyp_start_beat=int(g.start_beat),
        hyp_onsets=list(g.start_beats),
        ref_onsets=ref_on[:-1],
        hyp_end_beat=int(g.start_beat) + g.total_beats,
        ref_end_beat=ref_on[-1],
        hyp_phases=[own.bar_position(b) for b in g.start_beats],
        ref_phases=[own.bar_position(b) for b in ref_on[:-1]],
        beats_per_bar=int(own.beats_per_bar),
        correct=correct,
    )


Scores = dict[str, dict[str, list[Scored]]]  # protocol -> condition -> dances, in the order scored


def score_jobs(
    jobs: list[tuple[Run, list[Dance]]],
    music: dict[str, TrackMusic],
    protocols=PROTOCOLS,
    controls: bool = True,
    method: str = "greedy",
    seed: int = 0,
    log=None,
) -> Scores:
    """Every dance of every job (a run and the dances held out for it, e.g. one job per fold) under every protocol;
    with ``controls`` also with another track's music and with none (a music-blind run: own music only)."""
    pool = {d.track_id: (d.dance_type, music[d.track_id]) for _, ds in jobs for d in ds if d.track_id in music}
    rng = np.random.default_rng(seed)
    out: Scores = {p: {c: [] for c in CONDITIONS} for p in protocols}
    for run, dances in jobs:
        reads = not isinstance(run.model, NgramModel) and bool(getattr(run.model.cfg, "use_music", False))
        for d in dances:
            m = music[d.track_id]
            other = other_track(d, pool, rng) if controls and reads else None
            for p in protocols:
                out[p]["own"].append(score_dance(run, d, m, p, method=method, seed=seed))
                if controls and reads:
                    out[p]["other"].append(
                        score_dance(run, d, m, p, read=other if other is not None else m, method=method, seed=seed)
                    )
                    out[p]["none"].append(score_dance(run, d, m, p, blind=True, method=method, seed=seed))
            if log:
                log(f"{d.name}: scored under {', '.join(protocols)}")
    for p in protocols:
        for c in ("other", "none"):
            if len(out[p][c]) != len(out[p]["own"]):
                out[p][c] = []  # a music-blind run in the mix: its controls equal its own figures
    return out


def _stats(scored: list[Scored], waits: bool) -> np.ndarray:
    if waits:
        return bleu_statistics([s.hyp_with_waits() for s in scored], [s.ref_with_waits() for s in scored])
    return bleu_statistics([without_waits(s.hyp) for s in scored], [without_waits(s.ref) for s in scored])


def _counts(scored: list[Scored]) -> np.ndarray:
    return np.array([[s.correct, len(s.ref)] for s in scored], dtype=np.int64)  # (n, 2)


def _paired(a: list[Scored], b: list[Scored], n_resamples: int, seed: int, accuracy: bool) -> dict:
    if [x.dance for x in a] != [x.dance for x in b]:
        raise ValueError("a paired comparison needs the same dances in the same order on both sides")
    out = {
        form: paired_bootstrap(_stats(a, w), _stats(b, w), n_resamples=n_resamples, seed=seed).row()
        for form, w in (("steps", False), ("waits", True))
    }
    if accuracy:
        out["accuracy"] = paired_bootstrap(
            _counts(a), _counts(b), accuracy_from_statistics, n_resamples=n_resamples, seed=seed
        ).row()
    return out


def timing(scored: list[Scored]) -> dict:
    """Timing and repetition of a set of dances against the expert's (see the module docstring)."""
    bpb = max(s.beats_per_bar for s in scored)
    hp = [p for s in scored for p in s.hyp_phases]
    rp = [p for s in scored for p in s.ref_phases]
    hyp, ref = [without_waits(s.hyp) for s in scored], [without_waits(s.ref) for s in scored]

    def med(v: list[float]) -> float:
        v = [x for x in v if np.isfinite(x)]
        return float(np.median(v)) if v else float("nan")

    return {
        "dances": len(scored),
        "start_error_beats": start_error_beats([s.hyp_start_beat for s in scored], [s.ref_start_beat for s in scored]),
        "end_error_beats": end_error_beats([s.hyp_end_beat for s in scored], [s.ref_end_beat for s in scored]),
        "length_ratio": length_ratio(
            [s.hyp_end_beat - s.hyp_start_beat for s in scored], [s.ref_end_beat - s.ref_start_beat for s in scored]
        ),
        "downbeat_share": [float(bar_phase_histogram(x, bpb)[0]) if x else float("nan") for x in (hp, rp)],
        "bar_phase_distance": bar_phase_distance(hp, rp, bpb),
        "edit_rate": edit_rate(hyp, ref),
        "distinct4_share": [med([distinct_ngram_share(x) for x in hyp]), med([distinct_ngram_share(x) for x in ref])],
        "longest_loop": [med([longest_loop(x) for x in hyp]), med([longest_loop(x) for x in ref])],
        "longest_loop_max": [max(longest_loop(x) for x in hyp), max(longest_loop(x) for x in ref)],
    }


def _types(scored: list[Scored]) -> list[str]:
    return sorted({s.dance_type for s in scored})


def corpus_scores(scored: list[Scored], accuracy: bool = False) -> dict:
    """Corpus BLEU-4 (both forms) of a set of dances, its size, and (teacher-forced) top-1 accuracy."""
    out = {
        "dances": len(scored),
        "bleu4": bleu_from_statistics(_stats(scored, False).sum(0)),
        "bleu4_waits": bleu_from_statistics(_stats(scored, True).sum(0)),
    }
    if accuracy:
        out["accuracy"] = accuracy_from_statistics(_counts(scored).sum(0))
    return out


def summarise(
    scores: Scores, floor: Scores | None = None, n_resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0
) -> dict:
    """The figures of :func:`score_jobs`' scores: per protocol BLEU-4 (steps only and with waits) with bootstrap
    intervals, teacher-forced top-1 accuracy, the controls as paired differences "model minus control" (and
    "model minus the floor" where ``floor``, scored on the same dances, is given), BLEU-4 and timing per dance type."""
    res: dict = {k: {} for k in ("bleu4", "bleu4_waits", "ci95", "ci95_waits", "controls", "by_type", "timing")}
    for p, by in scores.items():
        own = by["own"]
        if not own:
            continue
        for form, w in (("", False), ("_waits", True)):
            one = paired_bootstrap(_stats(own, w), _stats(own, w), n_resamples=n_resamples, seed=seed)
            res["bleu4" + form][p], res["ci95" + form][p] = one.a, list(one.a_ci95)
        tf = p == "teacher_forced"
        if tf:
            acc = paired_bootstrap(_counts(own), _counts(own), accuracy_from_statistics, n_resamples, seed)
            res["accuracy"] = {"teacher_forced": acc.a, "ci95": list(acc.a_ci95)}
        res["controls"][p] = {
            CONTROLS[c]: _paired(own, by[c], n_resamples, seed, tf) for c in ("other", "none") if by.get(c)
        }
        if by.get("other"):
            # a type with one evaluated track has no other music: those dances keep their own (a difference of 0)
            res["controls"][p]["other_music"]["own_music_kept"] = sum(s.read_track == s.track_id for s in by["other"])
        if floor is not None and floor.get(p, {}).get("own"):
            fl = {s.dance: s for s in floor[p]["own"]}
            missing = [s.dance for s in own if s.dance not in fl]
            if missing:
                raise ValueError(f"the floor was not scored on {missing[:3]}: it must see the same dances")
            vs = res["controls"][p]["ngram"] = _paired(own, [fl[s.dance] for s in own], n_resamples, seed, tf)
            if tf:
                res["accuracy"]["ngram"], res["accuracy"]["ngram_ci95"] = vs["accuracy"]["b"], vs["accuracy"]["b_ci95"]
        res["by_type"][p] = {dt: corpus_scores([s for s in own if s.dance_type == dt], tf) for dt in _types(own)}
        res["timing"][p] = {"all": timing(own)}
        for dt in _types(own):
            res["timing"][p][dt] = timing([s for s in own if s.dance_type == dt])
    res["n_dances"] = len(next(iter(scores.values()))["own"]) if scores else 0
    res["settings"] = settings(n_resamples, seed)
    return res


def settings(n_resamples: int, seed: int) -> dict:
    """What produced the figures: BLEU's signature, the bootstrap's settings, the controls."""
    return {
        "bleu": f"sacrebleu corpus BLEU-4 on 0..1, {bleu4_signature()}",
        "bootstrap": {
            "resamples": n_resamples,
            "seed": seed,
            "unit": "dance",
            "paired": True,
            "interval": "percentile 2.5-97.5",
            "draws": "sacrebleu's paired bootstrap: numpy default_rng(seed).choice(n_dances, (resamples, n_dances))",
        },
        "other_music": f"another evaluated track of the dance's type, beat-aligned, drawn by numpy default_rng({seed})",
        "no_music": "m_t = 0 and the has-music input off (training's music dropout)",
        "decoding": "greedy unless the caller says otherwise; teacher-forced: top-1 of the fused step score",
    }


# -- what a run is scored on ----------------------------------------------------------------------------------------


def heldout_for(run: Run, ds: Dataset) -> tuple[list[Dance], dict[str, TrackMusic], list[str]]:
    """The dances of ``ds`` held out for ``run``: approved dances by people, with music, of a type the run knows,
    that the run never trained on (no revision of the dance, no dance on one of its training or validation tracks);
    their music; and notes on what was left out."""
    dances, music, skipped = load_corpus(ds, run.vocab, include=())
    trained_ids = {x["choreography_id"] for x in run.trained_on}
    same_ds = Path(run.dataset_path).resolve() == Path(ds.root).resolve() if run.dataset_path else False
    seen_tracks = set(run.split.train + run.split.valid) if same_ds else set()
    types = {t for t in run.vocab.dance_type.values() if t}
    notes = [s for s in skipped if "not in the model's vocabulary" in s]
    out, trained, no_music, other_type = [], 0, 0, []
    for d in dances:
        if not d.has_music:
            no_music += 1
        elif d.choreography_id in trained_ids or d.track_id in seen_tracks:
            trained += 1
        elif d.dance_type not in types:
            other_type.append(d.name)
        else:
            out.append(d)
    if trained:
        notes.append(f"{trained} dances left out: the run trained on them or on their music")
    if no_music:
        notes.append(f"{no_music} dances left out: their track has no features")
    if other_type:
        notes.append(f"{len(other_type)} dances of a type the run was not trained on left out")
    if not out:
        raise DatasetError(
            f"{ds.root}: no dance to score the run on (approved by a person, with features, of a type it knows, "
            "not trained on)" + (f"; {'; '.join(notes)}" if notes else "")
        )
    return out, {t: music[t] for t in sorted({d.track_id for d in out})}, notes


def floor_of(run: Run) -> Run | None:
    """A neural run's n-gram (fitted on its training dances) as a run of its own, decoded alone: the floor it is
    compared with; None for an n-gram run or a run without one."""
    if isinstance(run.model, NgramModel) or run.lm is None:
        return None
    return dataclasses.replace(run, model=run.lm, lm=None, lm_weight=0.0)


def evaluate_on(
    run_dir: Path,
    ds: Dataset,
    method: str = "greedy",
    seed: int = 0,
    n_resamples: int = BOOTSTRAP_RESAMPLES,
    log=None,
) -> dict:
    """``choreo evaluate cau RUN --on DS``: every protocol on the dances of ``ds`` held out for the run, the music
    controls and the run's n-gram floor with paired intervals, timing per type."""
    run = load_run(Path(run_dir))
    dances, music, notes = heldout_for(run, ds)
    scores = score_jobs([(run, dances)], music, method=method, seed=seed, log=log)
    fl = floor_of(run)
    floor = score_jobs([(fl, dances)], music, controls=False, method="greedy", seed=seed) if fl else None
    res = summarise(scores, floor, n_resamples, seed)
    res["run"] = str(run_dir)
    res["model"] = run.train_config.model
    res["dataset"] = str(ds.root)
    res["dances"] = [d.name for d in dances]
    res["notes"] = notes
    res["settings"]["decoding"] = f"{method} (free, span, steps); teacher-forced: top-1 of the fused step score"
    res["settings"]["floor"] = "the run's own n-gram (its training dances), greedy" if fl else None
    return res


def fold_jobs(ds: Dataset, cv_dir: Path, model: str) -> tuple[list[tuple[Run, list[Dance]]], dict[str, TrackMusic]]:
    """The folds of a ``choreo crossval`` folder for one model: each fold's run and the dances of its held-out
    tracks (approved by people, with music), in fold order; and the tracks' music."""
    runs = sorted(Path(cv_dir, model).glob("fold*/run.json"), key=lambda p: int(p.parent.name[4:]))
    if not runs:
        raise DatasetError(f"{cv_dir}: no {model} folds (expected {model}/fold0/run.json, ...)")
    loaded = [load_run(p.parent) for p in runs]
    dances, music, _ = load_corpus(ds, loaded[0].vocab, include=())  # the folds share the dataset's vocabulary
    jobs = [(run, [d for d in dances if d.has_music and d.track_id in set(run.split.test)]) for run in loaded]
    return jobs, music


def format_text(res: dict) -> str:
    """The figures as tables: BLEU-4 per protocol with intervals, the controls, timing of the free dances."""

    def ci(v: list[float]) -> str:
        return f"[{v[0]:.3f}, {v[1]:.3f}]"

    lines = [
        f"{res.get('model', 'model')} on {res.get('n_dances', 0)} held-out dances",
        "| protocol | BLEU-4 steps only (95 % CI) | BLEU-4 with waits (95 % CI) |",
        "|---|---|---|",
    ]
    for p in res["bleu4"]:
        lines.append(
            f"| {p} | {res['bleu4'][p]:.3f} {ci(res['ci95'][p])} | {res['bleu4_waits'][p]:.3f} "
            f"{ci(res['ci95_waits'][p])} |"
        )
    if "accuracy" in res:
        a = res["accuracy"]
        lines.append(f"teacher-forced top-1 accuracy {a['teacher_forced']:.3f} {ci(a['ci95'])}")
    lines += ["", "| protocol | model minus | BLEU-4 steps only difference (95 % CI) |", "|---|---|---|"]
    for p, ctl in res["controls"].items():
        for name, v in ctl.items():
            lines.append(f"| {p} | {name} | {v['steps']['diff']:+.3f} {ci(v['steps']['diff_ci95'])} |")
    t = res["timing"].get("free", {})
    if t:
        lines += [
            "",
            "| type (free) | dances | start error | end error | length ratio | downbeat share (expert) | edit rate | "
            "distinct 4-grams (expert) | longest loop (expert) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for dt, v in t.items():
            lines.append(
                f"| {dt} | {v['dances']} | {v['start_error_beats']:.1f} | {v['end_error_beats']:.1f} | "
                f"{v['length_ratio']:.2f} | {v['downbeat_share'][0]:.2f} ({v['downbeat_share'][1]:.2f}) | "
                f"{v['edit_rate']:.2f} | {v['distinct4_share'][0]:.2f} ({v['distinct4_share'][1]:.2f}) | "
                f"{v['longest_loop'][0]:.0f} ({v['longest_loop'][1]:.0f}) |"
            )
    s = res["settings"]
    lines.append(
        f"BLEU: {s['bleu']}; intervals: paired bootstrap over dances, {s['bootstrap']['resamples']} resamples, "
        f"seed {s['bootstrap']['seed']}"
    )
    for n in res.get("notes", []):
        lines.append(f"note: {n}")
    return "\n".join(lines)
