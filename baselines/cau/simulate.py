"""A simulated choreographer: how many actions the expert's dances take with suggestions, and with the palette alone.

Each evaluated dance is built from empty in the expert's order, on the expert's span (its start beat to where its
last step ends; the dance's own beats when it has no music). Before step ``i`` the accepted steps are the expert's
first ``i``. The choreographer takes the cheapest path (dynamic programming over the steps):

* a **strip key** (:data:`STRIP_ACTIONS`) when the expert's CAU is among the first :data:`STRIP_SIZE` suggestions;
* **accepting a continuation prefix** (:data:`ACCEPT_ACTIONS` for the whole prefix) when the continuation re-predicted
  from the first ``i`` steps begins with the expert's next steps (CAU and beats);
* else **today's palette** (:func:`palette_actions`).

A step whose beats differ from its CAU's usual count (``Vocabulary.beats``, what the strip and the palette place)
costs :data:`BEATS_EDIT_ACTIONS` more by a key or the palette, and a continuation never matches it.

The palette (``annotator/views/palette.py`` and ``annotator/views/edit.py`` as of this module): the Edit view's
"Place" button places the palette's chosen CAU at the beat cursor, which then moves on to the step's end, and the
"Beats" field follows the chosen CAU. Choosing a CAU in the selectbox: click it, type part of its name to filter,
pick it; then click Place: :data:`PALETTE_ACTIONS` = 4. One of the last five CAUs placed is a button (key 1-5), then
Place: :data:`RECENT_ACTIONS` = 2. The palette alone is that: 2 when the CAU is among the last five distinct CAUs
used, else 4.

Hit rates count the steps that are not ``NIL`` waits (steps only, as BLEU's steps-only score); actions count every
step. Bootstrap intervals resample dances (paired: the same draws for both music conditions and both ways of
working), percentile intervals.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from choreo.baselines.cau.data import NIL, Dance, TrackMusic
from choreo.baselines.cau.suggest import AcceptedStep, SuggestContext, Suggester

STRIP_SIZE = 9  # the strip's keys 1-9
STRIP_ACTIONS = 1  # a strip key places the suggestion at the cursor
ACCEPT_ACTIONS = 1  # one key accepts the continuation up to the chosen step
PALETTE_ACTIONS = 4  # click the CAU selectbox, type part of the name, pick it, click Place
RECENT_ACTIONS = 2  # a recent-CAU button (key 1-5), click Place
RECENT_IN_PALETTE = 5  # the palette's recent buttons
BEATS_EDIT_ACTIONS = 1  # set the Beats field when the step's beats are not its CAU's usual count
HIT_KS = (1, 3, 5, 9)
LOOKAHEAD = 32  # longest continuation prefix the simulation checks


@dataclass(kw_only=True)
class DanceTrace:
    """One simulated dance."""

    name: str
    dance_type: str
    n_steps: int
    ranks: list[int]  # (n_steps,) 1-based rank of the expert's CAU among the suggestions (0: not among them)
    is_step: list[bool]  # (n_steps,) not a NIL wait
    run_length: list[int]  # (n_steps,) how many expert steps the continuation from there matches
    actions_suggest: int
    actions_palette: int
    how: list[str] = field(default_factory=list)  # per action: "strip", "accept:N", "palette", "recent"


def palette_actions(dance: Dance, i: int, usual_beats: int) -> tuple[int, str]:
    """Actions the palette alone takes for step ``i`` (with its recent buttons), and which way."""
    recent: list[str] = []
    for c in reversed(dance.caus[:i]):
        if c not in recent:
            recent.append(c)
    extra = BEATS_EDIT_ACTIONS if dance.n_beats[i] != usual_beats else 0
    if dance.caus[i] in recent[:RECENT_IN_PALETTE]:
        return RECENT_ACTIONS + extra, "recent"
    return PALETTE_ACTIONS + extra, "palette"


def simulate_dance(
    sg: Suggester, dance: Dance, music: TrackMusic | None, k: int = STRIP_SIZE, lookahead: int = LOOKAHEAD
) -> DanceTrace:
    """Build ``dance`` from empty with the suggestions of ``sg`` (``music``: the track the suggestions read, None =
    none); see the module docstring for the costs."""
    beats = dance.step_beats()
    end = int(beats[-1])
    n = len(dance.caus)
    expert = [
        AcceptedStep(cau=c, start_beat=int(b), n_beats=int(nb)) for c, b, nb in zip(dance.caus, beats, dance.n_beats)
    ]
    ranks, runs = [], []
    for i in range(n):
        ctx = SuggestContext(
            dance_type=dance.dance_type,
            steps=expert[:i],
            cursor_beat=int(beats[i]),
            end_beat=end,
            track_id=dance.track_id,
            music=music,
        )
        sug = [s.cau for s in sg.suggest(ctx, k)]
        ranks.append(sug.index(dance.caus[i]) + 1 if dance.caus[i] in sug else 0)
        length = 0
        if ranks[-1] == 1:  # the continuation's first step is the first suggestion: no match can start otherwise
            for s in sg.iter_continuation(ctx):
                if i + length >= n or s != expert[i + length] or length >= lookahead:
                    break
                length += 1
        runs.append(length)
    usual = [int(sg.beats[sg.vocab.index[c]]) if c in sg.vocab.index else -1 for c in dance.caus]
    palette = [palette_actions(dance, i, usual[i]) for i in range(n)]
    # cheapest path from step i to the end: best[i] = min(single step, accept a matching prefix of l >= 2 steps)
    best = [0] * (n + 1)
    choice: list[tuple[int, str]] = [(1, "")] * n
    for i in range(n - 1, -1, -1):
        single, how = palette[i]
        if 0 < ranks[i] <= k:
            key = STRIP_ACTIONS + (BEATS_EDIT_ACTIONS if dance.n_beats[i] != usual[i] else 0)
            if key < single:
                single, how = key, "strip"
        best[i], choice[i] = single + best[i + 1], (1, how)
        for length in range(2, runs[i] + 1):
            if ACCEPT_ACTIONS + best[i + length] < best[i]:
                best[i], choice[i] = ACCEPT_ACTIONS + best[i + length], (length, f"accept:{length}")
    how_list, i = [], 0
    while i < n:
        how_list.append(choice[i][1])
        i += choice[i][0]
    return DanceTrace(
        name=dance.name,
        dance_type=dance.dance_type,
        n_steps=n,
        ranks=ranks,
        is_step=[c != NIL for c in dance.caus],
        run_length=runs,
        actions_suggest=best[0],
        actions_palette=sum(a for a, _ in palette),
        how=how_list,
    )


def _figures(traces: list[DanceTrace]) -> dict:
    """Hit rates over steps (NIL waits left out), actions per step, their ratio: pooled over the dances' steps."""
    steps = sum(sum(t.is_step) for t in traces)
    n = sum(t.n_steps for t in traces)
    hit = {
        str(k): sum(sum(1 for r, s in zip(t.ranks, t.is_step) if s and 0 < r <= k) for t in traces) / max(steps, 1)
        for k in HIT_KS
    }
    a_s = sum(t.actions_suggest for t in traces)
    a_p = sum(t.actions_palette for t in traces)
    return {
        "hit_rate": hit,
        "actions_per_step": {"suggest": a_s / max(n, 1), "palette": a_p / max(n, 1)},
        "actions_ratio": a_s / a_p if a_p else float("nan"),
        "n_dances": len(traces),
        "n_steps": n,
    }


def _arrays(traces: list[DanceTrace]) -> dict[str, np.ndarray]:
    """Per-dance sums, (n_dances,) each, for the bootstrap."""
    out = {
        "steps": np.array([sum(t.is_step) for t in traces], float),
        "n": np.array([t.n_steps for t in traces], float),
        "a_s": np.array([t.actions_suggest for t in traces], float),
        "a_p": np.array([t.actions_palette for t in traces], float),
    }
    for k in HIT_KS:
        out[f"hit{k}"] = np.array(
            [sum(1 for r, s in zip(t.ranks, t.is_step) if s and 0 < r <= k) for t in traces], float
        )
    return out


def bootstrap(own: list[DanceTrace], shuffled: list[DanceTrace], n_boot: int = 1000, seed: int = 0) -> dict:
    """Paired percentile 95 % intervals over dances (numpy ``default_rng(seed)``, ``n_boot`` resamples): hit rates,
    the actions ratio, and the music's gain (own music minus another track's) for both."""
    a, b = _arrays(own), _arrays(shuffled)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(own), size=(n_boot, len(own)))  # (n_boot, n_dances)

    def rate(x: dict, key: str, den: str) -> np.ndarray:
        return x[key][idx].sum(1) / np.maximum(x[den][idx].sum(1), 1)  # (n_boot,)

    def ci(v: np.ndarray) -> list[float]:
        return [float(np.percentile(v, 2.5)), float(np.percentile(v, 97.5))]

    out: dict = {"hit_rate": {}, "shuffled_hit_rate": {}, "music_gain": {"hit_rate": {}}}
    for k in HIT_KS:
        ha, hb = rate(a, f"hit{k}", "steps"), rate(b, f"hit{k}", "steps")
        out["hit_rate"][str(k)], out["shuffled_hit_rate"][str(k)] = ci(ha), ci(hb)
        out["music_gain"]["hit_rate"][str(k)] = ci(ha - hb)
    ra, rb = rate(a, "a_s", "a_p"), rate(b, "a_s", "a_p")
    out["actions_ratio"], out["shuffled_actions_ratio"] = ci(ra), ci(rb)
    out["music_gain"]["actions_ratio"] = ci(ra - rb)
    return out


def other_track(dance: Dance, pool: dict[str, tuple[str, TrackMusic]], rng: np.random.Generator) -> TrackMusic | None:
    """The music of another track of the dance's type from ``pool`` (track -> (type, music)), drawn by ``rng``;
    None when the type has no other track."""
    others = sorted(t for t, (dt, _) in pool.items() if dt == dance.dance_type and t != dance.track_id)
    if not others:
        return None
    return pool[others[int(rng.integers(len(others)))]][1]


def evaluate(
    jobs: list[tuple[Suggester, list[Dance]]],
    music: dict[str, TrackMusic],
    seed: int = 0,
    n_boot: int = 1000,
    k: int = STRIP_SIZE,
    log=None,
) -> dict:
    """Simulate every dance of every job (a suggester and the dances it is evaluated on, e.g. one per fold), with
    the dance's own music and with another track's of its type; the figures overall and per type, with paired
    bootstrap intervals. ``music``: the tracks' music (dances whose track is absent are simulated without)."""
    rng = np.random.default_rng(seed)
    pool = {d.track_id: (d.dance_type, music[d.track_id]) for _, ds in jobs for d in ds if d.track_id in music}
    own: list[DanceTrace] = []
    shuffled: list[DanceTrace] = []
    reads_music = any(sg.reads_music for sg, _ in jobs)
    for sg, dances in jobs:
        for d in dances:
            m = music.get(d.track_id) if d.has_music else None
            t = simulate_dance(sg, d, m, k)
            own.append(t)
            if sg.reads_music and m is not None:
                other = other_track(d, pool, rng)
                shuffled.append(simulate_dance(sg, d, other, k) if other is not None else t)
            else:
                shuffled.append(t)  # music-blind suggestions: another track changes nothing
            if log:
                log(f"{d.name}: {t.actions_suggest} actions with suggestions, {t.actions_palette} with the palette")
    if not own:
        raise ValueError("no dance to evaluate the suggestions on")
    res = _figures(own)
    sh = _figures(shuffled)
    res["shuffled_music"] = {key: sh[key] for key in ("hit_rate", "actions_per_step", "actions_ratio")}
    res["by_type"] = {}
    for dt in sorted({t.dance_type for t in own}):
        o = [t for t in own if t.dance_type == dt]
        s = [t for t, u in zip(shuffled, own) if u.dance_type == dt]
        f = _figures(o)
        f["shuffled_music"] = {key: v for key, v in _figures(s).items() if key in ("hit_rate", "actions_ratio")}
        f["ci95"] = bootstrap(o, s, n_boot, seed)
        res["by_type"][dt] = f
    res["ci95"] = bootstrap(own, shuffled, n_boot, seed)
    res["settings"] = {
        "strip_size": k,
        "hit_ks": list(HIT_KS),
        "actions": {
            "strip": STRIP_ACTIONS,
            "accept_continuation": ACCEPT_ACTIONS,
            "palette": PALETTE_ACTIONS,
            "recent_button": RECENT_ACTIONS,
            "recent_buttons": RECENT_IN_PALETTE,
            "beats_edit": BEATS_EDIT_ACTIONS,
        },
        "continuation": f"greedy from the fused scorer, prefixes up to {LOOKAHEAD} steps checked",
        "fusion_weights": asdict(jobs[0][0].weights) if jobs else None,
        "music_read": reads_music,
        "shuffled_music": "another track of the same dance type among the evaluated ones, drawn by "
        f"numpy default_rng({seed})"
        if reads_music
        else "not applicable: the suggestions do not read the music (figures equal the own-music ones)",
        "bootstrap": {"resamples": n_boot, "seed": seed, "unit": "dance", "paired": True, "interval": "percentile"},
        "hit_rate_counts": "steps without NIL waits",
    }
    res["traces"] = [asdict(t) for t in own]
    return res


def jobs_for_run(run, ds, on_other: bool = False) -> tuple[list[tuple[Suggester, list[Dance]]], dict[str, TrackMusic]]:
    """A run's suggester (its passages: the dances it trained on) and the dances it is evaluated on: its held-out
    tracks' dances; ``on_other`` (``ds`` is not the run's dataset): every dance of ``ds`` it did not train on."""
    from choreo.baselines.cau.data import load_corpus
    from choreo.baselines.cau.train import split_corpus

    dances, music, _ = load_corpus(ds, run.vocab, include=None)
    trained = {(x["choreography_id"], x["revision"]) for x in run.trained_on}
    if on_other:
        test = [d for d in dances if (d.choreography_id, d.revision) not in trained]
        passages = [d for d in dances if (d.choreography_id, d.revision) in trained]
    else:
        part = split_corpus(dances, run.split)
        test, passages = part["test"], part["train"] + part["valid"]
    return [(Suggester.from_run(run, passages), test)], music


def jobs_for_ngram_folds(
    ds, n_folds: int = 5, seed: int = 0
) -> tuple[list[tuple[Suggester, list[Dance]]], dict[str, TrackMusic]]:
    """The n-gram alone, k-fold over the dataset's tracks (stratified by type, as the protocol's folds, but over
    every track with a dance, music or not): each fold's grammar and passages are the other folds' dances."""
    from choreo.baselines.cau.data import build_vocabulary, fold_assignment, load_corpus

    vocab = build_vocabulary(ds)
    dances, music, _ = load_corpus(ds, vocab, include=None)
    folds = fold_assignment({d.track_id: d.dance_type for d in dances}, n_folds, seed)
    jobs = []
    for f in range(n_folds):
        test = [d for d in dances if folds[d.track_id] == f]
        rest = [d for d in dances if folds[d.track_id] != f]
        if test and rest:
            jobs.append((Suggester.from_dances(vocab, rest), test))
    return jobs, music


def format_text(res: dict) -> str:
    """The figures as a table: overall and per type, own music and another track's."""
    ks = [str(k) for k in HIT_KS]
    head = f"{'':8} {'dances':>6} {'steps':>6} " + " ".join(f"{'@' + k:>6}" for k in ks)
    head += f" {'act/step':>8} {'palette':>8} {'ratio':>6} {'ratio (other music)':>20}"
    rows = [head]

    def row(name: str, f: dict) -> str:
        hr = " ".join(f"{f['hit_rate'][k]:6.3f}" for k in ks)
        return (
            f"{name:8} {f['n_dances']:6d} {f['n_steps']:6d} {hr} {f['actions_per_step']['suggest']:8.2f} "
            f"{f['actions_per_step']['palette']:8.2f} {f['actions_ratio']:6.3f} "
            f"{f['shuffled_music']['actions_ratio']:20.3f}"
        )

    for dt, f in res["by_type"].items():
        rows.append(row(dt, f))
    rows.append(row("all", res))
    ci = res["ci95"]
    gain = ci["music_gain"]["hit_rate"]["1"]
    rows.append(
        "95 % CI (paired bootstrap over dances, "
        f"{res['settings']['bootstrap']['resamples']} resamples, seed {res['settings']['bootstrap']['seed']}): "
        + ", ".join(f"@{k} {ci['hit_rate'][k][0]:.3f}-{ci['hit_rate'][k][1]:.3f}" for k in ks)
        + f"; ratio {ci['actions_ratio'][0]:.3f}-{ci['actions_ratio'][1]:.3f}"
        + f"; music's gain in @1 {gain[0]:+.3f} to {gain[1]:+.3f}"
    )
    a = res["settings"]["actions"]
    rows.append(
        f"hit rates: expert's CAU among the first k suggestions (NIL waits left out); actions: strip key {a['strip']}, "
        f"accept a continuation {a['accept_continuation']}, palette {a['palette']} (a recent button "
        f"{a['recent_button']}), +{a['beats_edit']} for unusual beats; {res['settings']['shuffled_music']}"
    )
    return "\n".join(rows)
