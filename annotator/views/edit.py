"""The Edit view: the track figure with the steps, the palette, the edit buttons, the steps, playback, the model
draft and Submit. It runs as a fragment, so a click reruns it alone (see :func:`edit_fragment`)."""

from __future__ import annotations

import numpy as np
import streamlit as st

from choreo.annotator import session, widgets
from choreo.annotator.figures import AXES, PlainFigure, figure, figure_pick
from choreo.annotator.lane import steps_lane
from choreo.annotator.text import plain
from choreo.annotator.twin_charts import show_figure, show_music
from choreo.annotator.views.dance import audio, budget_of, dance_caption, dance_list_stale, submit_button
from choreo.annotator.views.model_draft import model_draft_panel
from choreo.annotator.views.palette import palette_panel, palette_prepare
from choreo.annotator.views.steps import steps_section
from choreo.annotator.views.strip import strip_panel
from choreo.dataset import editing
from choreo.dataset.editing import Delete, Duplicate, Insert, InsertNil, Move, Place, Replace
from choreo.dataset.music.placement import dance_beat_times, extend_beat_times


@st.fragment
def edit_fragment(
    ds,
    t,
    tr,
    row,
    cid: str,
    ctx: session.SaveContext,
    grid,
    place,
    beat_times,
    duration_s,
    autosave: bool,
    grid_note: str,
) -> None:
    """The Edit view as a fragment: a click on its buttons or figure reruns only this part.

    The page above it (track, dance, caption of the revision, conflict box, sidebar)
    reruns only when an edit wrote to the dataset or met a conflict, or a burst went
    idle: then the whole page runs again, so it never shows an old revision.
    """
    if widgets.PAGE_STALE.pop() or session.end_bursts(ds, idle_only=True) or dance_list_stale(str(tr["track_id"])):
        st.rerun(scope="app")
    e = session.edit_of(cid)
    if grid is not None and place is not None:  # the steps may have changed since the page ran: their beats with them
        beat_times = dance_beat_times(grid.times_s, place.offset_beat, budget_of(e.history.present))
    if cid in session.unsaved():  # the sidebar's marker is drawn by the page: this one follows the fragment's edits
        st.html('<div class="choreo-unsaved" style="display:none"></div>')
    edit_view(ds, t, tr, row, e, ctx, grid, place, beat_times, duration_s, autosave, grid_note)


def edit_figure(tr, row, specs, grid, place, duration_s) -> PlainFigure:
    """The Edit view's figure as the session shows it: its x axis, the beat cursor, a model draft."""
    draft = widgets.MODEL_DRAFT.of(row["choreography_id"]).get()
    return figure(
        tr,
        row,
        specs,
        grid,
        place,
        duration_s,
        axis=widgets.X_AXIS.get(),
        cursor_beat=widgets.AT_BEAT.get_or(None),  # None before the cursor's field is first drawn
        draft=draft["steps"] if draft else None,
    )


def edit_music(tr, row, specs, grid, place, duration_s) -> None:
    """The Edit view's music chart, drawn by the page above the fragment (:func:`show_music`)."""
    show_music(edit_figure(tr, row, specs, grid, place, duration_s), widgets.TRACK_FIGURE.name)


def _axis_changed() -> None:
    # the music chart is drawn outside the fragment: a new x axis reruns the page, so it follows
    widgets.PAGE_STALE.set(True)


def on_figure(ds, cid: str, ctx: session.SaveContext, autosave: bool, beat_times) -> None:
    """A click or box select on the Edit figure (runs before the page, so the page shows the result at once).

    A click on a beat moves the beat cursor there, or places the chosen CAU there when
    *click places* is on; a click on a step selects it; a box selects the run of steps in it.
    """
    beats, steps, box = figure_pick(widgets.TRACK_FIGURE.get(), widgets.FIGURE_TRACES.get())
    specs = session.edit_of(cid).history.present
    starts = editing.step_start_beats([x.n_beats for x in specs]) if specs else np.zeros(0, int)
    if box is not None and beat_times is not None and specs:
        # A box takes the steps whose middle is inside it (plotly itself goes by a bar's end).
        ends = starts + np.array([x.n_beats for x in specs])
        t = extend_beat_times(beat_times, int(ends[-1]))
        mid = (t[starts] + t[ends]) / 2
        steps = [int(i) for i in np.flatnonzero((mid >= box[0]) & (mid <= box[1]))]
        beats = []
        if not steps:
            return
    if steps and (box is not None or not beats):
        lo, hi = steps[0], steps[-1]
        widgets.RUN_FROM.set(lo)
        widgets.RUN_TO.set(hi)
        widgets.MOVE_TO.set(min(len(specs), hi + 1) if lo > 0 else len(specs))
        widgets.AT_BEAT.set(int(starts[lo]))
        widgets.FIGURE_NOTE.set(f"selected step {lo}" if lo == hi else f"selected steps {lo}-{hi}")
    elif beats:
        b = beats[0]
        cau = widgets.PALETTE_CAU.get()
        if widgets.CLICK_PLACES.get() and cau:
            n = 1 if cau == "NIL" else int(widgets.STEP_BEATS.get())
            widgets.FIGURE_NOTE.set(f"clicked dance beat {b}")
            session.do(ds, cid, Place(str(cau), n, b), ctx, autosave)
        else:
            widgets.AT_BEAT.set(b)
            widgets.FIGURE_NOTE.set(f"beat cursor at dance beat {b}")


def edit_view(
    ds,
    t,
    tr,
    row,
    e: session.Edit,
    ctx: session.SaveContext,
    grid,
    place,
    beat_times,
    duration_s,
    autosave: bool,
    grid_note: str = "",
) -> None:
    specs = e.history.present
    lib = editing.Library.from_tables(t["caus"], t["clips"], t["c3d_files"])
    warnings = editing.check_sequence(
        specs, str(tr["dance_type"]), lib, beat_times_s=beat_times, audio_duration_s=duration_s
    )
    _cursor(e)
    palette_prepare(ds, str(tr["dance_type"]))
    _figure(ds, tr, row, e, ctx, grid, place, beat_times, duration_s, autosave, grid_note, warnings)
    strip_panel(ds, tr, e, ctx, grid, place, autosave)
    left, right = st.columns([2, 3])
    with left:
        cau, n = palette_panel(ds, t, str(tr["dance_type"]))
    with right:
        _edit_panel(ds, e, ctx, cau, n, autosave)
    steps_section(specs, beat_times, warnings)
    if beat_times is not None:
        _playback(tr, e, grid, beat_times)
    widgets.edit_view_drawn()
    if grid is not None and place is not None:
        model_draft_panel(ds, tr, e, ctx, grid, place, beat_times, autosave)
    if specs:
        _submit(ds, row, e, ctx)


def _figure(
    ds, tr, row, e: session.Edit, ctx, grid, place, beat_times, duration_s, autosave: bool, grid_note: str, warnings
) -> None:
    """The steps lane under the music chart the page drew (a steps chart where the dance has no grid), the dance's
    caption and the x axis. The lane is the fragment's first element: its answer to an edit reaches the browser
    before the rest of the view is drawn again."""
    cid = e.choreography_id
    if grid is not None and place is not None and e.history.present:
        steps_lane(ds, e, ctx, grid, place, warnings, autosave, str(widgets.X_AXIS.get()))
        how = ""
    else:
        fig = edit_figure(tr, row, e.history.present, grid, place, duration_s)
        widgets.FIGURE_TRACES.set(fig.names)
        show_figure(
            fig,
            widgets.TRACK_FIGURE.name,
            with_music=False,
            on_select=lambda: on_figure(ds, cid, ctx, autosave, beat_times),
            selection_mode=("points", "box"),
        )
        note = widgets.FIGURE_NOTE.get()
        how = (
            "Click a beat mark to move the beat cursor (or place the CAU, with *click places* on); click a step to "
            "select it; drag a box over steps to select a run; scroll to zoom." + (f" Last: {note}." if note else "")
        )
    st.caption(dance_caption(row, e, place, grid, grid_note))
    f1, f2 = st.columns([2, 3])
    widgets.X_AXIS.remember(
        f1.radio(
            "x axis",
            AXES,
            horizontal=True,
            key=widgets.X_AXIS.name,
            label_visibility="collapsed",
            on_change=_axis_changed,
        ),
    )
    if how:
        f2.caption(how)


def _cursor(e: session.Edit) -> None:
    """The beat cursor's value before anything reads it: at the dance's end when a dance opens, else where it was."""
    cid, specs = e.choreography_id, e.history.present
    if widgets.AT_BEAT_FOR.get() != cid:  # a dance opens with the cursor at its end
        widgets.AT_BEAT.set(budget_of(specs))
        widgets.AT_BEAT_FOR.set(cid)
    widgets.AT_BEAT.restore(budget_of(specs), cid)  # not beat 0: the next placement would go to the dance's start


def _edit_panel(ds, e: session.Edit, ctx: session.SaveContext, cau: str | None, n: int, autosave: bool) -> None:
    """The beat cursor and Place, the run of steps and the buttons acting on it, save, questions and messages."""
    from choreo.annotator.player import KEYS_JS, SHORTCUTS

    cid, specs = e.choreography_id, e.history.present
    h1, h2 = st.columns([3, 1])
    h1.markdown("**Edit**")
    with h2.popover("Keys", width="stretch"):
        st.markdown("\n".join(f"- **{k}**: {what}" for k, what in SHORTCUTS))
    st.html(KEYS_JS, unsafe_allow_javascript=True)
    can = bool(ctx.annotator) and e.conflict is None
    edit = dict(on_click=session.do, width="stretch")

    def args(op) -> tuple:
        return (ds, cid, op, ctx, autosave)

    a1, a2 = st.columns(2)
    at = a1.number_input(
        "At dance beat",
        0,
        100000,
        key=widgets.AT_BEAT.name,
        help="Where the CAU goes; snaps to the step there. Moves on after each placement.",
    )
    widgets.AT_BEAT.remember(int(at), cid)
    a2.write("")
    a2.button(
        f"Place {plain(cau or '')} at beat {at}",
        key="btn_place",
        type="primary",
        disabled=not can or cau is None,
        args=args(Place(cau or "", int(n), int(at))),
        **edit,
    )
    n_steps = len(specs)
    lo, hi, to = _run_fields(cid, n_steps)
    has_run = can and n_steps > 0
    r1 = st.columns(4)
    r1[0].button(
        "Insert before", key="btn_insert", disabled=not can or cau is None, args=args(Insert(lo, cau or "", n)), **edit
    )
    r1[1].button(
        "Replace",
        key="btn_replace",
        disabled=not has_run or cau is None,
        args=args(Replace(lo, hi, cau or "", n)),
        **edit,
    )
    r1[2].button("Delete", key="btn_delete", disabled=not has_run, args=args(Delete(lo, hi)), **edit)
    r1[3].button("Duplicate", key="btn_duplicate", disabled=not has_run, args=args(Duplicate(lo, hi)), **edit)
    r2 = st.columns(4)
    r2[0].button("Move", key="btn_move", disabled=not has_run, args=args(Move(lo, hi, to)), **edit)
    r2[1].button(
        "Insert NIL",
        key="btn_nil",
        disabled=not can,
        help="Wait one beat at the beat cursor (before the step there; select a step to put the cursor on it)",
        args=args(InsertNil(_step_at(specs, int(at)))),
        **edit,
    )
    h = e.history
    for col, label, key, able, tip, redo in (
        (r2[2], "Undo", "btn_undo", h.can_undo, h.undo_label, False),
        (r2[3], "Redo", "btn_redo", h.can_redo, h.redo_label, True),
    ):
        col.button(
            label,
            key=key,
            disabled=not (can and able),
            width="stretch",
            help=plain(tip) if tip else tip,
            on_click=session.undo,
            args=(ds, cid, ctx, autosave, redo),
        )
    _save_button(ds, e, ctx, can, autosave)
    _question_and_messages(ds, e, ctx, autosave)


def _step_at(specs, beat: int) -> int:
    """The index of the step at dance beat ``beat`` (the number of steps at or past the dance's end)."""
    counts = [x.n_beats for x in specs]
    if beat >= sum(counts):
        return len(specs)
    k = editing.step_at_beat(editing.step_start_beats(counts), counts, beat)
    return len(specs) if k is None else int(k)


def _run_fields(cid: str, n_steps: int) -> tuple[int, int, int]:
    """The run of steps the buttons act on, as (first, end (excluded), the step to move it before)."""
    b1, b2, b3 = st.columns(3)
    last = max(n_steps - 1, 0)
    widgets.RUN_FROM.restore(0, cid, valid=lambda v: 0 <= v <= last)
    widgets.RUN_TO.restore(0, cid, valid=lambda v: 0 <= v <= last)
    widgets.MOVE_TO.restore(n_steps, cid, valid=lambda v: 0 <= v <= n_steps)
    lo = widgets.RUN_FROM.remember(b1.number_input("Steps from", 0, last, key=widgets.RUN_FROM.name), cid)
    hi = widgets.RUN_TO.remember(b2.number_input("to (incl.)", 0, last, key=widgets.RUN_TO.name), cid)
    to = widgets.MOVE_TO.remember(b3.number_input("Move before step", 0, n_steps, key=widgets.MOVE_TO.name), cid)
    return int(min(lo, hi)), int(max(lo, hi)) + 1, int(to)


def _save_button(ds, e: session.Edit, ctx: session.SaveContext, can: bool, autosave: bool) -> None:
    """Without autosave, Save draft; with it, Save now while a burst is kept (it ends the burst at once)."""
    if not autosave:
        st.button(
            "Save draft" + (" (unsaved changes)" if e.history.dirty else ""),
            key="btn_save",
            disabled=not (can and e.history.dirty),
            on_click=lambda: session.save(
                ds, e, ctx, "saved: " + editing.diff_text(e.history.saved, e.history.present)
            ),
        )
    elif e.working is not None:  # ends the burst now instead of at the next pause
        n = len(e.working.edits)
        st.button(
            f"Save now ({n} edit{'s' if n != 1 else ''} kept)",
            key="btn_save",
            disabled=not can,
            on_click=session.end_burst,
            args=(ds, e.choreography_id),
        )


def _question_and_messages(ds, e: session.Edit, ctx: session.SaveContext, autosave: bool) -> None:
    """The held edit's question with Yes and Cancel, or the note that one will be asked; errors; the last message."""
    cid = e.choreography_id
    if e.pending is not None:
        p = e.pending
        what = session.pending_text(p)
        st.warning(f'{plain(p.question)} Go ahead with "{plain(what)}"?', icon=":material/front_hand:")
        y, n_ = st.columns(2)
        y.button(
            "Yes, edit this dance" if p.for_dance else "Yes, add the waits",
            key="consent_yes",
            type="primary",
            width="stretch",
            on_click=session.answer,
            args=(ds, cid, ctx, autosave, True),
        )
        n_.button(
            "Cancel",
            key="consent_no",
            width="stretch",
            on_click=session.answer,
            args=(ds, cid, ctx, autosave, False),
        )
    elif ctx.ask and not e.consent:
        st.caption(f":material/front_hand: {plain(ctx.ask)} You will be asked before the first edit.")
    for msg in e.errors:
        st.error(plain(msg))
    if e.last_message:
        kept = e.working is not None and e.working.specs == e.history.present
        st.caption(
            # Material icons, drawn by Streamlit's own font: an emoji needs a colour-emoji font the browser may lack
            (":material/check_circle: " if not e.history.dirty else "" if kept else ":material/edit: ")
            + plain(e.last_message)
            + ("" if not e.history.dirty or kept else " - not saved yet")
        )
    if not ctx.annotator:
        st.info("Enter your name in the sidebar to edit.")


def _playback(tr, e: session.Edit, grid, beat_times) -> None:
    """Play from the dance's start, a step, a beat or the beat cursor, with the exact-start player and beat clicks."""
    cid, specs = e.choreography_id, e.history.present
    opts = ["dance start"] + [f"step {i}: {s.cau}" for i, s in enumerate(specs)] + ["a beat", "the beat cursor"]
    p1, p2, p3 = st.columns([2, 1, 1])
    widgets.PLAY_FROM.restore(opts[0], cid, valid=lambda v: v in opts)
    pick = widgets.PLAY_FROM.remember(p1.selectbox("Play from", opts, key=widgets.PLAY_FROM.name), cid)
    bt = extend_beat_times(beat_times, max(budget_of(specs), int(widgets.AT_BEAT.get())))
    if pick == "a beat":
        widgets.PLAY_BEAT.restore(0, cid, valid=lambda v: 0 <= v <= budget_of(specs))
        b = widgets.PLAY_BEAT.remember(
            p2.number_input("dance beat", 0, budget_of(specs), key=widgets.PLAY_BEAT.name), cid
        )
        start = float(bt[int(b)])
    elif pick == "the beat cursor":
        start = float(bt[int(widgets.AT_BEAT.get())])
    elif pick == "dance start":
        start = float(beat_times[0])
    else:
        k = int(pick.split(":")[0].split()[1])
        start = float(beat_times[int(editing.step_start_beats([s.n_beats for s in specs])[k])])
    widgets.METRONOME.restore(False)
    click = widgets.METRONOME.remember(
        p3.toggle(
            "Click on the beats",
            key=widgets.METRONOME.name,
            help="A click on every grid beat while it plays, higher on downbeats",
        ),
    )
    audio(tr, start)
    if grid is not None:
        from choreo.annotator.player import player_html

        st.iframe(player_html(start, grid.times_s, grid.beat_in_bar == 1, click), height=22)


def _submit(ds, row, e: session.Edit, ctx: session.SaveContext) -> None:
    c1, _ = st.columns([1, 3])
    with c1:
        submit_button(ds, row, e, ctx, key="btn_submit")
