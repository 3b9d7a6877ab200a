"""The suggestion strip's model side: which :class:`~choreo.baselines.cau.suggest.Suggester` a tab uses, and the
context it is asked in, built from the dance being edited and the beat cursor.

The grammar and the passages come from the dataset's dances that train models (their latest revision approved by a
person, :func:`choreo.baselines.cau.data.training_revisions`), so what the strip proposes is what the reviewers
accepted; while no dance of the type is approved yet, every current dance of the type stands in (the strip's caption
says which). The suggester is built once per set of those revisions and kept (:func:`suggester`); a save that does not
change an approved revision reuses it.

Beats: the edit view counts dance beats (0 = the dance's first beat), the suggestions grid beats of the track; with a
beat grid, grid beat = dance beat + the dance's offset. Without one, both are dance beats and the suggestions read no
music.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
import streamlit as st

from choreo.annotator import state
from choreo.baselines.cau.data import NIL, TrackMusic, build_vocabulary, current_dances, track_music, training_revisions
from choreo.baselines.cau.suggest import AcceptedStep, SuggestContext, Suggester, Suggestion
from choreo.dataset import editing

GRAMMAR = "the dance type's grammar (n-gram)"  # the strip's source when no run is chosen
CONTINUATION_KEYS = 9  # Shift+1 ... Shift+9 accept the continuation's first k steps


@dataclass(frozen=True, kw_only=True)
class Strip:
    """What the strip shows at the cursor: the suggestions (best first), the continuation and what they came from."""

    suggestions: list[Suggestion]
    continuation: list[AcceptedStep]  # grid beats (dance beats without a grid)
    offset_beat: int  # grid beat of dance beat 0 (0 without a grid)
    cursor_beat: int  # dance beat the first suggestion goes to (the cursor, snapped to the step there)
    end_beat: int | None  # dance beat the span ends at (exclusive), None = open
    note: str  # where the grammar and the passages come from, what the run is


def training_key(choreographies: pd.DataFrame, caus: pd.DataFrame) -> str:
    """What the suggester depends on in the dataset, as a digest: the revisions that train, the library's CAUs and
    their beats."""
    tr = training_revisions(choreographies)
    key = (
        tuple(sorted(zip(tr["choreography_id"].astype(str), tr["revision"].astype(int)))),
        tuple(sorted(zip(caus["cau"].astype(str), caus["n_beats"].fillna(0).astype(int)))),
    )
    return hashlib.sha256(repr(key).encode()).hexdigest()


@st.cache_resource(show_spinner=False, max_entries=16)
def training_key_at(root: str, revision: int) -> str:
    """:func:`training_key` of the dataset at ``revision``, worked out once per revision (a strip key must not
    read the tables)."""
    t = state.tables_at(root, revision)
    return training_key(t["choreographies"], t["caus"])


@st.cache_resource(show_spinner="Preparing the suggestions...", max_entries=4)
def suggester(root: str, key: str, run_dir: str | None, dance_type: str) -> tuple[Suggester, str]:
    """The suggester for ``dance_type`` (the grammar, or the run at ``run_dir``), and a line on its sources. ``key``
    (:func:`training_key`) names the dataset state it was built from."""
    from choreo.baselines.cau.train import load_run

    ds = state.dataset()
    approved = [d for d in current_dances(ds, include=()) if d.dance_type == dance_type]
    passages = approved or [d for d in current_dances(ds) if d.dance_type == dance_type]
    what = (
        f"{len(approved)} approved dance{'s' if len(approved) != 1 else ''}"
        if approved
        else f"{len(passages)} dance{'s' if len(passages) != 1 else ''} of the type (none approved yet)"
    )
    if run_dir is None:
        return Suggester.from_dances(build_vocabulary(ds), passages), f"grammar and passages from {what}"
    run = load_run(Path(run_dir))
    sg = Suggester.from_run(run, passages)
    return sg, f"{Path(run_dir).name} ({run.train_config.model}); passages from {what}"


@st.cache_resource(show_spinner=False, max_entries=8)
def music_of(root: str, track_id: str, audio_sha256: str) -> TrackMusic:
    """The track's grid and features as the models read them (kept per audio file)."""
    return track_music(state.dataset(), track_id)


def context(
    dance_type: str,
    specs: Sequence[editing.StepSpec],
    at_beat: int,
    offset_beat: int,
    span_end_beat: int | None,
    grid_beats: int | None,
    music: TrackMusic | None,
    track_id: str | None = None,
) -> tuple[SuggestContext, int]:
    """The context at the beat cursor ``at_beat`` [dance beats], and the dance beat the next step goes to.

    The accepted steps are those before the cursor (a cursor inside a step stands at that step's start, where
    :class:`~choreo.dataset.editing.Place` puts a CAU), with the NIL waits that placing past the dance's end adds,
    and without the waits that open the dance (the models start a dance at its first step). The span ends at
    ``span_end_beat`` [dance beats] when given, else where the music's beat grid ends (``grid_beats``, grid beats),
    less the beats of the steps after the cursor, which a placement pushes back.
    """
    counts = [s.n_beats for s in specs]
    total = int(sum(counts))
    cursor = editing.placed_start(specs, editing.Place("", 1, int(at_beat))) if specs else int(at_beat)
    starts = editing.step_start_beats(counts) if specs else np.zeros(0, int)
    steps = [
        AcceptedStep(cau=s.cau, start_beat=int(b) + offset_beat, n_beats=int(s.n_beats))
        for s, b in zip(specs, starts)
        if b < cursor
    ]
    steps += [AcceptedStep(cau=NIL, start_beat=b + offset_beat, n_beats=1) for b in range(total, cursor)]
    while steps and steps[0].cau == NIL:
        steps.pop(0)
    after = int(sum(c for c, b in zip(counts, starts) if b >= cursor))
    if span_end_beat is not None:
        end: int | None = offset_beat + int(span_end_beat) - after
    elif grid_beats is not None:
        end = int(grid_beats) - after
    else:
        end = None
    if end is not None:
        end = max(end, offset_beat + cursor)  # a full span offers nothing, rather than refusing the cursor
    ctx = SuggestContext(
        dance_type=dance_type,
        steps=steps,
        cursor_beat=offset_beat + cursor,
        end_beat=end,
        track_id=track_id,
        music=music,
    )
    return ctx, cursor


def strip(sg: Suggester, ctx: SuggestContext, offset_beat: int, cursor: int, note: str, k: int = 9) -> Strip:
    """The strip at ``ctx``: the first ``k`` suggestions and the continuation's first :data:`CONTINUATION_KEYS`
    steps."""
    cont = []
    for s in sg.iter_continuation(ctx):
        cont.append(s)
        if len(cont) >= CONTINUATION_KEYS:
            break
    end = None if ctx.end_beat is None else ctx.end_beat - offset_beat
    return Strip(
        suggestions=sg.suggest(ctx, k),
        continuation=cont,
        offset_beat=offset_beat,
        cursor_beat=cursor,
        end_beat=end,
        note=note,
    )


def source_text(s: Suggestion) -> str:
    """The source as the strip names it: model, grammar, passage of DANCE (beat), recently used."""
    if s.source == "passage" and s.passage_dance:
        return f"passage of {s.passage_dance}"
    return {"recent": "recently used"}.get(s.source, s.source)
