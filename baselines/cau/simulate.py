"""A simulated choreographer: how many actions the expert's dances take with suggestions, and with the palette alone.

Each evaluated dance is built from empty in the expert's order, on the expert's span (its start beat to where its
last step ends; the dance's own beats when it has no music). Before step ``i`` the accepted steps are the expert's
first ``i``. The choreographer takes the cheapest path (dynamic programming over the steps):

* a **strip key** (:data:`STRIP_ACTIONS`) when the expert's CAU is among the first :data:`STRIP_SIZE` suggestions
  (keys 1-9);
* **accepting a continuation prefix**: the strip shows the continuation re-predicted from the first ``i`` steps, at
  most :data:`CONTINUATION_KEYS` = 9 of its steps, and Shift+1..Shift+9 accept its first ``L`` of them
  (:data:`ACCEPT_ACTIONS` = 1 for the whole prefix, ``1 <= L <= 9``) when they are the expert's next ``L`` steps (CAU
  and beats). A longer match is taken as several accepts: after one the continuation is re-predicted from the
  accepted steps (the simulation checks :data:`LOOKAHEAD` = 9 steps from each position), so a match of 20 steps
  costs 3. A prefix of one step is the first strip key again (the same cost);
* else **the palette** (:func:`palette_actions`).

A step whose beats differ from its CAU's usual count (``Vocabulary.beats``, what the strip and the palette place)
costs :data:`BEATS_EDIT_ACTIONS` more by a key or the palette, and a continuation never matches it.

The palette (``annotator/views/palette.py`` and ``annotator/views/edit.py`` as of this module): the Edit view's
"Place" button places the palette's chosen CAU at the beat cursor, which then moves on to the step's end, and the
"Beats" field follows the chosen CAU. Choosing a CAU in the selectbox: click it, type part of its name to filter,
pick it; then click Place: :data:`PALETTE_ACTIONS` = 4. The palette has no recent-CAU buttons any more (the recent
CAUs are one of the strip's sources, see :mod:`choreo.baselines.cau.suggest`), so the palette alone is 4 for every
step (plus the beats edit).

The fusion weights of a fold's suggester are chosen from :data:`WEIGHT_GRID` on that fold's training side alone
(:func:`choose_weights_ngram`, :func:`choose_weights_run`), never on the dances it is scored on.

Hit rates count the steps that are not ``NIL`` waits (steps only, as BLEU's steps-only score); actions count every
step. Bootstrap intervals resample dances (paired: the same draws for both music conditions and both ways of
working), percentile intervals.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from choreo.baselines.cau.data import NIL, Dance, TrackMusic
from choreo.baselines.cau.ngram import NgramModel
from choreo.baselines.cau.suggest import AcceptedStep, FusionWeights, SuggestContext, Suggester

STRIP_SIZE = 9  # the strip's keys 1-9
STRIP_ACTIONS = 1  # a strip key places the suggestion at the cursor
CONTINUATION_KEYS = 9  # the continuation's steps on the strip: Shift+1..Shift+9
ACCEPT_ACTIONS = 1  # Shift+L accepts the continuation's first L steps
PALETTE_ACTIONS = 4  # click the CAU selectbox, type part of the name, pick it, click Place
BEATS_EDIT_ACTIONS = 1  # set the Beats field when the step's beats are not its CAU's usual count
HIT_KS = (1, 3, 5, 9)
LOOKAHEAD = CONTINUATION_KEYS  # longest continuation prefix one accept takes (a longer match: accept again)


@dataclass(kw_only=True)
class DanceTrace:
    """One simulated dance."""

    name: str
    dance_type: str
    n_steps: int
    ranks: list[int]  # (n_steps,) 1-based rank of the expert's CAU among the suggestions (0: not among them)
    is_step: list[bool]  # (n_steps,) not a NIL wait
    run_length: list[int]  # (n_steps,) how many expert steps the continuation from there matches (<= LOOKAHEAD)
    actions_suggest: int
    actions_palette: int
    how: list[str] = field(default_factory=list)  # per action: "strip", "accept:N", "palette"


def palette_actions(dance: Dance, i: int, usual_beats: int) -> tuple[int, str]:
    """Actions the palette alone takes for step ``i``, and which way (the selectbox and Place, whatever came
    before)."""
    extra = BEATS_EDIT_ACTIONS if dance.n_beats[i] != usual_beats else 0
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
    # cheapest path from step i to the end: best[i] = min(single step, accept a matching prefix of 1 <= l <= 9 steps);
    # a prefix of one step costs what the first strip key does, which the strict comparison keeps
    best = [0] * (n + 1)
    choice: list[tuple[int, str]] = [(1, "")] * n
    for i in range(n - 1, -1, -1):
        single, how = palette[i]
        if 0 < ranks[i] <= k:
            key = STRIP_ACTIONS + (BEATS_EDIT_ACTIONS if dance.n_beats[i] != usual[i] else 0)
            if key < single:
                single, how = key, "strip"
        best[i], choice[i] = single + best[i + 1], (1, how)
        for length in range(1, min(runs[i], CONTINUATION_KEYS) + 1):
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
    control: bool = True,
) -> dict:
    """Simulate every dance of every job (a suggester and the dances it is evaluated on, e.g. one per fold), with
    the dance's own music and with another track's of its type; the figures overall, per job (``by_job``) and per
    type, with paired bootstrap intervals. ``music``: the tracks' music (dances whose track is absent are simulated
    without). ``control`` False: no other track's music (its figures are the own-music ones)."""
    rng = np.random.default_rng(seed)
    pool = {d.track_id: (d.dance_type, music[d.track_id]) for _, ds in jobs for d in ds if d.track_id in music}
    own: list[DanceTrace] = []
    shuffled: list[DanceTrace] = []
    reads_music = any(sg.reads_music for sg, _ in jobs)
    job_of: list[int] = []  # (n_dances,) the job each trace belongs to
    for j, (sg, dances) in enumerate(jobs):
        for d in dances:
            job_of.append(j)
            m = music.get(d.track_id) if d.has_music else None
            t = simulate_dance(sg, d, m, k)
            own.append(t)
            if control and sg.reads_music and m is not None:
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
    res["by_job"] = []  # per job (e.g. per fold), its own dances pooled
    for j in range(len(jobs)):
        o = [t for t, i in zip(own, job_of) if i == j]
        if o:
            f = _figures(o)
            sh_j = _figures([t for t, i in zip(shuffled, job_of) if i == j])
            f["shuffled_music"] = {key: sh_j[key] for key in ("hit_rate", "actions_ratio")}
            res["by_job"].append({"job": j, **f})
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
            "continuation_keys": CONTINUATION_KEYS,
            "palette": PALETTE_ACTIONS,
            "beats_edit": BEATS_EDIT_ACTIONS,
        },
        "continuation": f"greedy from the fused scorer; Shift+L accepts its first L <= {CONTINUATION_KEYS} steps, a "
        "longer match takes several accepts (re-predicted after each)",
        "fusion_weights": [asdict(sg.weights) for sg, _ in jobs],  # per job (fold)
        "music_read": reads_music,
        "shuffled_music": "another track of the same dance type among the evaluated ones, drawn by "
        f"numpy default_rng({seed})"
        if reads_music and control
        else "not computed (figures equal the own-music ones)"
        if reads_music
        else "not applicable: the suggestions do not read the music (figures equal the own-music ones)",
        "bootstrap": {"resamples": n_boot, "seed": seed, "unit": "dance", "paired": True, "interval": "percentile"},
        "hit_rate_counts": "steps without NIL waits",
    }
    res["traces"] = [asdict(t) for t in own]
    res["shuffled_traces"] = [asdict(t) for t in shuffled]
    return res


def traces_of(res: dict, key: str = "traces") -> list[DanceTrace]:
    """The traces an :func:`evaluate` result carries (``key``: "traces", or "shuffled_traces" for another track's
    music), as records again."""
    return [DanceTrace(**t) for t in res[key]]


def paired_difference(a: list[DanceTrace], b: list[DanceTrace], n_boot: int = 1000, seed: int = 0) -> dict:
    """``a`` minus ``b`` on the same dances (e.g. two models' suggestions): the pooled differences of the hit rates
    and of the actions ratio, with paired percentile 95 % intervals over dances (as :func:`bootstrap`)."""
    if [t.name for t in a] != [t.name for t in b]:
        raise ValueError("a paired difference needs the same dances in the same order on both sides")
    fa, fb = _figures(a), _figures(b)
    ci = bootstrap(a, b, n_boot, seed)["music_gain"]
    return {
        "hit_rate": {k: fa["hit_rate"][k] - fb["hit_rate"][k] for k in fa["hit_rate"]},
        "actions_ratio": fa["actions_ratio"] - fb["actions_ratio"],
        "ci95": ci,
        "n_dances": len(a),
    }


# the fusion weights the evaluation chooses among (model or grammar / passage / recent), by an inner k-fold over a
# fold's training dances: the lowest actions ratio, ties by the higher hit rate @5, then the order here
WEIGHT_GRID = (
    FusionWeights(model=1.0, passage=0.0, recent=0.0),
    FusionWeights(model=0.9, passage=0.1, recent=0.0),
    FusionWeights(model=0.8, passage=0.2, recent=0.0),
    FusionWeights(model=0.8, passage=0.1, recent=0.1),
    FusionWeights(model=0.7, passage=0.2, recent=0.1),
)
INNER_FOLDS = 4
SELECT_BY = "the lowest actions ratio (ties: the higher hit rate @5, then the grid's order)"


def _pick(sgs: list[tuple[Suggester, list[Dance], dict[str, TrackMusic]]], grid, k: int) -> tuple[FusionWeights, list]:
    """The grid's best weights over the inner jobs (a suggester, its dances, their music), and every weight's score."""
    scored = []
    for w in grid:
        traces = []
        for sg, dances, music in sgs:
            sg.weights = w  # the caches (decoder states, encodings) do not depend on the weights
            traces += [simulate_dance(sg, d, music.get(d.track_id) if d.has_music else None, k) for d in dances]
        f = _figures(traces)
        scored.append({"weights": asdict(w), "actions_ratio": f["actions_ratio"], "hit_rate_5": f["hit_rate"]["5"]})
    best = min(range(len(grid)), key=lambda i: (scored[i]["actions_ratio"], -scored[i]["hit_rate_5"], i))
    return grid[best], scored


def choose_weights_ngram(
    vocab, dances: list[Dance], n_folds: int = INNER_FOLDS, seed: int = 0, grid=WEIGHT_GRID, k: int = STRIP_SIZE
) -> tuple[FusionWeights, dict]:
    """The grammar's fusion weights from ``grid`` by an inner ``n_folds``-fold over ``dances`` alone (tracks
    stratified by type, :func:`~choreo.baselines.cau.data.fold_assignment` with ``seed``): each inner fold's grammar
    and passages are the other inner folds' dances. Returns the choice and how (every weight's inner score); dances
    of a single track leave nothing to hold out: the defaults."""
    from choreo.baselines.cau.data import fold_assignment

    folds = fold_assignment({d.track_id: d.dance_type for d in dances}, n_folds, seed)
    inner: list[tuple[Suggester, list[Dance], dict[str, TrackMusic]]] = []
    for f in range(n_folds):
        test = [d for d in dances if folds[d.track_id] == f]
        rest = [d for d in dances if folds[d.track_id] != f]
        if test and rest:
            inner.append((Suggester.from_dances(vocab, rest), test, {}))
    if not inner:  # a single training track: nothing to hold out
        return FusionWeights(), {
            "chosen": asdict(FusionWeights()),
            "on": f"{len(dances)} training dances on one track: too few to hold any out, the frozen defaults",
            "by": SELECT_BY,
            "scores": [],
        }
    best, scored = _pick(inner, grid, k)
    return best, {
        "chosen": asdict(best),
        "on": f"inner {n_folds}-fold over {len(dances)} training dances",
        "by": SELECT_BY,
        "scores": scored,
    }


def choose_weights_run(
    run, train: list[Dance], valid: list[Dance], music: dict[str, TrackMusic], grid=WEIGHT_GRID, k: int = STRIP_SIZE
) -> tuple[FusionWeights, dict]:
    """A run's fusion weights from ``grid``: an n-gram run by the inner k-fold over its training dances (``train +
    valid``, what it fitted on); a neural run on its validation tracks' dances (``valid``: early stopping read them,
    the network and its n-gram did not learn from them), with ``train`` as the passages; without validation
    dances, the defaults."""
    if isinstance(run.model, NgramModel):
        return choose_weights_ngram(run.vocab, train + valid, grid=grid, k=k)
    if not valid:
        return FusionWeights(), {
            "chosen": asdict(FusionWeights()),
            "on": "no validation dances: the frozen defaults",
            "by": SELECT_BY,
            "scores": [],
        }
    best, scored = _pick([(Suggester.from_run(run, train), valid, music)], grid, k)
    return best, {
        "chosen": asdict(best),
        "on": f"the run's {len(valid)} validation dances",
        "by": SELECT_BY,
        "scores": scored,
    }


def jobs_for_run(
    run, ds, on_other: bool = False, select: bool = True
) -> tuple[list[tuple[Suggester, list[Dance]]], dict[str, TrackMusic], list[dict]]:
    """A run's suggester (its passages: the dances it trained on) and the dances it is evaluated on: its held-out
    tracks' dances; ``on_other`` (``ds`` is not the run's dataset): every dance of ``ds`` it did not train on.
    ``select``: the fusion weights chosen by :func:`choose_weights_run` (not with ``on_other``: the defaults);
    the third item says how (one entry, empty without a choice)."""
    from choreo.baselines.cau.data import load_corpus
    from choreo.baselines.cau.train import split_corpus

    dances, music, _ = load_corpus(ds, run.vocab, include=None)
    trained = {(x["choreography_id"], x["revision"]) for x in run.trained_on}
    weights, how = FusionWeights(), []
    if on_other:
        test = [d for d in dances if (d.choreography_id, d.revision) not in trained]
        passages = [d for d in dances if (d.choreography_id, d.revision) in trained]
    else:
        part = split_corpus(dances, run.split)
        test, passages = part["test"], part["train"] + part["valid"]
        if select:
            weights, chosen = choose_weights_run(run, part["train"], part["valid"], music)
            how = [chosen]
    return [(Suggester.from_run(run, passages, weights), test)], music, how


def jobs_for_ngram_folds(
    ds, n_folds: int = 5, seed: int = 0, select: bool = True
) -> tuple[list[tuple[Suggester, list[Dance]]], dict[str, TrackMusic], list[dict]]:
    """The n-gram alone, k-fold over the dataset's tracks (stratified by type, as the protocol's folds, but over
    every track with a dance, music or not): each fold's grammar and passages are the other folds' dances.
    ``select``: each fold's fusion weights chosen by :func:`choose_weights_ngram` on its training dances alone
    (else the defaults); the third item says how, per fold."""
    from choreo.baselines.cau.data import build_vocabulary, fold_assignment, load_corpus

    vocab = build_vocabulary(ds)
    dances, music, _ = load_corpus(ds, vocab, include=None)
    folds = fold_assignment({d.track_id: d.dance_type for d in dances}, n_folds, seed)
    jobs, how = [], []
    for f in range(n_folds):
        test = [d for d in dances if folds[d.track_id] == f]
        rest = [d for d in dances if folds[d.track_id] != f]
        if test and rest:
            weights = FusionWeights()
            if select:
                weights, chosen = choose_weights_ngram(vocab, rest, seed=seed)
                how.append({"fold": f, **chosen})
            jobs.append((Suggester.from_dances(vocab, rest, weights), test))
    return jobs, music, how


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
        f"accept up to {a['continuation_keys']} steps of the continuation {a['accept_continuation']}, palette "
        f"{a['palette']}, +{a['beats_edit']} for unusual beats; "
        f"{res['settings']['shuffled_music']}"
    )
    choice = res["settings"].get("weight_choice")
    rows.append(
        "fusion weights (model or grammar / passage / recent) per fold: "
        + ", ".join(weights_text(w) for w in res["settings"]["fusion_weights"])
        + (
            f"; chosen by {choice[0]['by']} on each fold's training dances"
            if isinstance(choice, list) and choice
            else "; the frozen defaults"
        )
    )
    return "\n".join(rows)


def weights_text(w: dict) -> str:
    """Fusion weights as model/passage/recent, e.g. 0.9/0.1/0."""
    return "/".join(f"{w[s]:g}" for s in ("model", "passage", "recent"))
