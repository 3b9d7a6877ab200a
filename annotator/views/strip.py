"""The Edit view's suggestion strip: the 9 most likely next CAUs at the beat cursor (keys 1-9 place one there) and the
continuation, the best completion of the steps so far (Shift+1 ... Shift+9 accept its first k steps).

It is drawn from the dance as it stands in this run (the steps, the cursor, the span's end), so it follows every
placement, undo, selection and span change of the dance being edited. The model side is
:mod:`choreo.annotator.suggestions`.
"""

from __future__ import annotations

from pathlib import Path

import streamlit as st

from choreo.annotator import session, state, suggestions, widgets
from choreo.annotator.text import plain
from choreo.annotator.views.model_draft import find_runs
from choreo.dataset.editing import Place


def _run_choice() -> tuple[str | None, float]:
    """The run the strip asks (None: the grammar), and its run.json's time (a replaced run is read anew)."""
    names = [suggestions.GRAMMAR] + [str(r) for r in find_runs()]
    widgets.STRIP_RUN.restore(names[0], valid=lambda v: v in names)
    pick = widgets.STRIP_RUN.remember(
        st.selectbox(
            "Suggestions from",
            names,
            key=widgets.STRIP_RUN.name,
            help="The grammar (a 4-gram of the dance type and the expert passages) answers at once; a trained run "
            "reads the accepted steps and the music at the cursor (see docs: the suggestion strip).",
        )
    )
    if pick == suggestions.GRAMMAR:
        return None, 0.0
    try:
        return pick, (Path(pick) / "run.json").stat().st_mtime
    except OSError:
        return pick, 0.0


def _span_end(cid: str) -> int | None:
    widgets.STRIP_END.restore(0, cid, valid=lambda v: 0 <= v <= 100000)
    v = widgets.STRIP_END.remember(
        st.number_input(
            "Span ends at beat",
            0,
            100000,
            key=widgets.STRIP_END.name,
            help="The dance beat the span ends at: only steps that end by it are suggested. 0: where the music ends.",
        ),
        cid,
    )
    return int(v) if v else None


def _take(ds, cid: str, ctx: session.SaveContext, autosave: bool, ops: tuple, comment: str) -> None:
    session.take_steps(ds, cid, ctx, autosave, ops, comment)


def compute_strip(ds, tr, e: session.Edit, grid, place, run: str | None, run_time: float, span_end: int | None):
    """The strip of this dance at the cursor, or (None, why there is none)."""
    dance_type = str(tr["dance_type"])
    key = f"{suggestions.training_key_at(str(ds.root), state.revision())}:{run_time}"
    try:
        sg, note = suggestions.suggester(str(ds.root), key, run, dance_type)
        music = None
        if sg.reads_music and grid is not None and isinstance(tr["sha256"], str):
            music = suggestions.music_of(str(ds.root), str(tr["track_id"]), str(tr["sha256"]))
        offset = int(place.offset_beat) if grid is not None and place is not None else 0
        c, cursor = suggestions.context(
            dance_type,
            e.history.present,
            int(widgets.AT_BEAT.get()),
            offset,
            span_end,
            len(grid.times_s) if grid is not None else None,
            music,
            str(tr["track_id"]),
        )
        if sg.run is not None and music is None:
            note += " - this track has no music features, so the run's grammar answers without the music"
        return suggestions.strip(sg, c, offset, cursor, note), ""
    except (OSError, ValueError, KeyError) as exc:
        return None, str(exc)


def strip_panel(ds, tr, e: session.Edit, ctx: session.SaveContext, grid, place, autosave: bool) -> None:
    """The strip: a button per suggestion (keys 1-9), a button per continuation step (Shift+1-9), the run and span."""
    cid = e.choreography_id
    can = bool(ctx.annotator) and e.conflict is None
    h1, h2, h3 = st.columns([3, 2, 1])
    h1.markdown("**Suggestions at the beat cursor** (keys 1-9)")
    with h2:
        run, run_time = _run_choice()
    with h3:
        span_end = _span_end(cid)
    s, why = compute_strip(ds, tr, e, grid, place, run, run_time, span_end)
    if s is None:
        st.caption(f"No suggestions: {plain(why)}")
        return
    if not s.suggestions:
        st.caption(f"No CAU of this dance type fits before the span's end (dance beat {s.end_beat}).")
        return
    cols = st.columns(len(s.suggestions))
    for i, (col, x) in enumerate(zip(cols, s.suggestions)):
        col.button(
            f"{i + 1} · {plain(x.cau)}",
            key=f"sugg_{i}",
            width="stretch",
            disabled=not can,
            help=f"key {i + 1}: place {x.cau} ({x.n_beats} beats) at dance beat {s.cursor_beat}; "
            f"{x.score:.0%}, {suggestions.source_text(x)}" + (f" (beat {x.passage_beat})" if x.passage_dance else ""),
            on_click=session.do,
            args=(ds, cid, Place(x.cau, x.n_beats, s.cursor_beat), ctx, autosave),
        )
        col.caption(f"{x.n_beats} b · {plain(suggestions.source_text(x))}")
    if s.continuation:
        st.markdown(f"**Continuation** from dance beat {s.cursor_beat} (Shift+1-9 accepts up to that step)")
        cols = st.columns(suggestions.CONTINUATION_KEYS)
        for k, (col, c) in enumerate(zip(cols, s.continuation), start=1):
            ops = tuple(Place(x.cau, x.n_beats, x.start_beat - s.offset_beat) for x in s.continuation[:k])
            col.button(
                f"⇧{k} {plain(c.cau)}",
                key=f"cont_{k}",
                width="stretch",
                disabled=not can,
                help=f"Shift+{k}: accept the continuation's first {k} step{'s' if k != 1 else ''}, "
                f"up to {c.cau} at dance beat {c.start_beat - s.offset_beat} ({c.n_beats} beats)",
                on_click=_take,
                args=(ds, cid, ctx, autosave, ops, f"accepted {k} suggested step{'s' if k != 1 else ''}"),
            )
    st.caption(
        plain(s.note)
        + (f"; span to dance beat {s.end_beat}" if s.end_beat is not None else "")
        + ". Each suggestion shows its beats and source; the palette below places any other CAU."
    )
