"""One browser tab's edit of one dance: its undo history, the revision it was edited from, saves and conflicts.

The steps being edited live in ``st.session_state`` as an :class:`~dataset.editing.History`;
every change to the dataset goes through :mod:`dataset.annotation`. A save that
finds someone else's newer revision is refused by the dataset layer; the edit is
kept here, with the other revision, until the user merges, keeps theirs or keeps mine.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd
import streamlit as st

from dataset import annotation, editing
from dataset.editing import EditError, History, Op, Place, Specs, describe, rebase
from dataset.store import ConflictError, DatasetError


@dataclass
class Conflict:
    message: str
    their_revision: int
    their_annotator: str
    their_specs: Specs


@dataclass
class Edit:
    """The state of one dance in this tab."""

    choreography_id: str
    base_revision: int  # the dataset revision of the dance these edits start from
    history: History
    conflict: Conflict | None = None
    last_message: str = ""
    errors: list[str] = field(default_factory=list)
    consent: bool = False  # the editor agreed to edit a dance that is not their own draft (asked once per tab)
    pending: tuple | None = None  # ('do', op) or ('undo', redo): the edit waiting for that agreement


def key(cid: str) -> str:
    return f"edit:{cid}"


def load(cid: str, revision: int, specs: Specs) -> Edit:
    """This tab's edit of the dance, (re)started from the dataset when there is nothing unsaved."""
    e: Edit | None = st.session_state.get(key(cid))
    if e is None or (e.base_revision != revision and not e.history.dirty and e.conflict is None and e.pending is None):
        # Nothing unsaved here: follow the dataset (another tab or annotator saved) and keep undo only when it is ours.
        # An edit waiting for the editor's agreement was made on the revision shown: it stays on it (a conflict if it moved).
        e = Edit(cid, revision, History.start(specs) if e is None or e.history.present != specs else e.history)
        st.session_state[key(cid)] = e
    return e


@dataclass(frozen=True)
class SaveContext:
    """What a save needs besides the steps: who, and where the dance sits on the grid (for its end time)."""

    annotator: str
    grid_times_s: np.ndarray | None
    offset_beat: int | None
    ask: str | None = None  # what editing this dance does that the editor agrees to first (see annotation.edit_warning)


def _conflict(ds, e: Edit, exc: ConflictError) -> None:
    row, specs = annotation.current(ds, e.choreography_id)
    e.conflict = Conflict(str(exc), int(row["revision"]), str(row["annotator"]), specs)


def save(ds, e: Edit, ctx: SaveContext, comment: str) -> bool:
    """Write the present steps as a draft revision; on a conflict keep them and record the other revision."""
    try:
        rev = annotation.save_draft(ds, e.choreography_id, e.base_revision, e.history.present, ctx.annotator, comment,
                                    ctx.grid_times_s, ctx.offset_beat)
    except ConflictError as exc:
        _conflict(ds, e, exc)
        return False
    except DatasetError as exc:
        e.errors.append(str(exc))
        return False
    e.base_revision = rev
    e.history = e.history.mark_saved()
    e.last_message = f"saved revision {rev}: {comment}"
    return True


def _held(e: Edit, ctx: SaveContext, pending: tuple) -> bool:
    """Hold the edit until the editor agrees, when editing this dance needs agreement and none was given yet."""
    if ctx.ask is None or e.consent:
        return False
    e.pending = pending
    return True


def consent(ds, cid: str, ctx: SaveContext, autosave: bool, yes: bool) -> None:
    """The editor's answer to :attr:`SaveContext.ask`: apply the held edit (and the next ones), or drop it."""
    e: Edit = st.session_state[key(cid)]
    pending, e.pending = e.pending, None
    if not yes or pending is None:
        e.last_message = "nothing changed" if pending is not None else e.last_message
        return
    e.consent = True
    if pending[0] == "do":
        do(ds, cid, pending[1], ctx, autosave)
    else:
        undo(ds, cid, ctx, autosave, redo=pending[1])


def do(ds, cid: str, op: Op, ctx: SaveContext, autosave: bool) -> None:
    """Apply an edit (button callback); autosave writes it as a draft revision at once."""
    e: Edit = st.session_state[key(cid)]
    e.errors.clear()
    if _held(e, ctx, ("do", op)):
        return
    before = e.history.present
    try:
        e.history = e.history.do(op)
    except EditError as exc:
        e.errors.append(str(exc))
        return
    e.last_message = describe(op)
    if isinstance(op, Place):
        # The next CAU usually follows this one: move the beat cursor to the end of the step just placed.
        st.session_state["at_beat"] = editing.placed_start(before, op) + op.n_beats
    if autosave and e.conflict is None and ctx.annotator:
        save(ds, e, ctx, f"autosave: {describe(op)}")


def undo(ds, cid: str, ctx: SaveContext, autosave: bool, redo: bool = False) -> None:
    e: Edit = st.session_state[key(cid)]
    e.errors.clear()
    if _held(e, ctx, ("undo", redo)):
        return
    label = e.history.redo_label if redo else e.history.undo_label
    try:
        e.history = e.history.redo() if redo else e.history.undo()
    except EditError as exc:
        e.errors.append(str(exc))
        return
    e.last_message = f"{'redo' if redo else 'undo'}: {label}"
    if autosave and e.conflict is None and ctx.annotator and e.history.dirty:
        save(ds, e, ctx, f"autosave: {e.last_message}")


def resolve(ds, cid: str, how: str, ctx: SaveContext) -> None:
    """End a conflict: 'merge' replays my unsaved edits onto their revision, 'mine' saves my steps over theirs, 'theirs' takes theirs."""
    e: Edit = st.session_state[key(cid)]
    c = e.conflict
    if c is None:
        return
    e.errors.clear()
    if how == "theirs":
        e.history = History.start(c.their_specs)
        e.base_revision, e.conflict = c.their_revision, None
        e.last_message = f"took revision {c.their_revision} by {c.their_annotator}; your unsaved edits were dropped"
        return
    if how == "merge":
        ops = e.history.pending_ops()
        if ops is None:
            e.errors.append("your edits since the last save went through undo, so they cannot be replayed; keep yours or theirs")
            return
        r = rebase(c.their_specs, ops)
        e.history = _replay(c.their_specs, r.applied)
        note = f"merged {len(r.applied)} of your edits into revision {c.their_revision} by {c.their_annotator}"
        if r.skipped:
            note += "; skipped: " + "; ".join(f"{describe(op)} ({why})" for op, why in r.skipped)
    else:
        e.history = replace(e.history, saved=c.their_specs, saved_cursor=None)
        note = f"kept your steps over revision {c.their_revision} by {c.their_annotator} (theirs stays in the history)"
    e.base_revision, e.conflict = c.their_revision, None
    if save(ds, e, ctx, note):
        e.last_message = note


def _replay(start: Specs, ops) -> History:
    h = History.start(start)
    for op in ops:
        h = h.do(op)
    return h


def current_row(choreographies: pd.DataFrame, cid: str) -> pd.Series:
    mine = choreographies[choreographies["choreography_id"] == cid]
    return mine.loc[mine["revision"].idxmax()]
