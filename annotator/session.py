"""One browser tab's edit of one dance: its undo history, the revision it was edited from, saves and conflicts.

The steps being edited live in the tab's session (:data:`choreo.annotator.widgets.EDIT`) as an
:class:`~choreo.dataset.editing.History`;
every change to the dataset goes through :mod:`choreo.dataset.annotation`. A save that
finds someone else's newer revision is refused by the dataset layer; the edit is
kept here, with the other revision (:func:`record_conflict`), until the user merges, keeps theirs or keeps mine.

Autosave writes each edit to the person's working copy of the dance
(:class:`choreo.dataset.annotation.WorkingCopy`), not to the history; the burst of edits
becomes one revision when it ends: the person switches dance or page, presses
Save or Submit, or rests for :func:`choreo.dataset.annotation.burst_idle_s` (checked at
the next rerun). Reopening the dance as the same person restores the copy.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from datetime import datetime

import numpy as np

from choreo.annotator import widgets
from choreo.dataset import annotation, editing
from choreo.dataset.accounts import SessionToken
from choreo.dataset.choreography import current_revision
from choreo.dataset.editing import EditError, History, Op, Place, Specs, describe, rebase
from choreo.dataset.store import ConflictError, DatasetError


@dataclass
class Conflict:
    message: str
    their_revision: int
    their_annotator: str
    their_specs: Specs


@dataclass
class Pending:
    """An edit held until the editor answers a question about it."""

    action: str  # 'do' or 'undo'
    arg: object  # the Op for 'do'; redo (bool) for 'undo'
    question: str
    for_dance: bool  # the question is about editing this dance at all (asked once per tab), not about this edit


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
    pending: Pending | None = None
    working: annotation.WorkingCopy | None = None  # the burst kept in the person's working copy, not yet a revision
    working_ctx: SaveContext | None = None  # where the burst's revision will sit (its end time), as of its last edit
    looked_for: str = ""  # the person (person_key) whose working copy this tab has looked for


def _page_stale() -> None:
    widgets.PAGE_STALE.set(True)


def edit_of(cid: str) -> Edit:
    """This tab's edit of the dance (:func:`load` made it)."""
    e = widgets.EDIT.of(cid).get()
    if e is None:
        raise KeyError(f"no edit of {cid} in this tab")
    return e


def load(ds, cid: str, revision: int, specs: Specs, who: str = "") -> Edit:
    """This tab's edit of the dance, (re)started from the dataset when there is nothing unsaved.

    The first time a person opens the dance in this tab, their working copy of it (a
    burst of autosaved edits that never became a revision: the tab was closed) is
    restored, and the edit says so.
    """
    e = widgets.EDIT.of(cid).get()
    if e is None or (e.base_revision != revision and not e.history.dirty and e.conflict is None and e.pending is None):
        # Nothing unsaved here: follow the dataset (another tab or annotator saved) and keep undo only when it is ours.
        # An edit waiting for the editor's answer was made on the revision shown: it stays on it (a conflict if it
        # moved).
        e = Edit(cid, revision, History.start(specs) if e is None or e.history.present != specs else e.history)
        widgets.EDIT.of(cid).set(e)
    person = annotation.person_key(who)
    if person and e.looked_for != person and e.working is None and not e.history.dirty:
        e.looked_for = person
        try:
            wc = annotation.read_working_copy(ds, cid, who)
        except DatasetError as exc:
            e.errors.append(str(exc))
            wc = None
        if wc is not None:
            _restore(ds, e, wc, revision, specs)
    return e


def _restore(ds, e: Edit, wc: annotation.WorkingCopy, revision: int, specs: Specs) -> None:
    if wc.specs == specs:  # already in the dataset (the revision was written, the copy not yet removed)
        annotation.discard_working_copy(ds, e.choreography_id, wc.annotator)
        return
    # Restoring counts as an edit: the burst goes on from here instead of being committed at once as idle.
    e.working = replace(wc, updated_at_s=time.time())
    e.history = History((wc.specs,), (), 0, specs, None)
    e.base_revision = wc.base_revision
    when = datetime.fromtimestamp(wc.updated_at_s).strftime("%Y-%m-%d %H:%M")
    n = len(wc.edits)
    e.last_message = (
        f"restored your {n} unsaved edit{'s' if n != 1 else ''} of {when} (working copy of revision "
        f"{wc.base_revision}); "
        "they are saved as one revision when you pause, switch or press Save"
    )
    if wc.base_revision != revision:
        row, steps = current_revision(ds, e.choreography_id)
        theirs = editing.specs_from_steps(steps)
        e.conflict = Conflict(
            f"revision {int(row['revision'])} was saved by {row['annotator']} after your unsaved edits of revision "
            f"{wc.base_revision}",
            int(row["revision"]),
            str(row["annotator"]),
            theirs,
        )


def end_burst(ds, cid: str) -> bool:
    """End this tab's burst of autosaved edits of the dance: its working copy becomes one revision (False: nothing to
    do, or refused)."""
    e = widgets.EDIT.of(cid).get()
    if e is None or e.working is None:
        return False
    wc, ctx = e.working, e.working_ctx
    try:
        # What was kept, not what is shown: edits made since with autosave off, or by another name typed in this
        # tab, or whose keeping failed, are not the burst's and stay unsaved here.
        rev = annotation.commit_working_copy(
            ds,
            wc,
            None if ctx is None else ctx.grid_times_s,
            None if ctx is None else ctx.offset_beat,
            actor=widgets.SIGNED_IN.get(),  # the tab's session (signing out ends the bursts first)
        )
    except ConflictError as exc:
        record_conflict(ds, e, exc)  # the working copy stays: merge, mine or theirs
        return False
    except DatasetError as exc:
        e.errors.append(str(exc))
        return False
    e.working, e.base_revision = None, rev
    _page_stale()
    e.history = e.history.mark_saved_as(wc.specs)
    e.last_message = f"saved revision {rev}: {wc.comment()}"
    if e.history.dirty:
        e.last_message += "; the edits after it are not saved"
    return True


def bursts() -> list[str]:
    """The dances this tab holds a burst of autosaved edits of (kept in working copies, not yet revisions)."""
    return [e.choreography_id for e in widgets.EDIT.values() if isinstance(e, Edit) and e.working is not None]


def end_bursts(ds, idle_only: bool, now_s: float | None = None) -> list[str]:
    """End this tab's bursts: all of them (the person left the page), or those idle for burst_idle_s (checked at each
    rerun)."""
    now = time.time() if now_s is None else now_s
    idle = annotation.burst_idle_s()
    ended = []
    for e in widgets.EDIT.values():
        due = (
            isinstance(e, Edit)
            and e.working is not None
            and e.conflict is None
            and (not idle_only or now - e.working.updated_at_s >= idle)
        )
        if due and end_burst(ds, e.choreography_id):
            ended.append(e.choreography_id)
    return ended


def unsaved() -> list[str]:
    """The dances with edits in this tab that are neither in the dataset nor in a working copy."""
    return [
        v.choreography_id
        for v in widgets.EDIT.values()
        if isinstance(v, Edit) and v.history.dirty and (v.working is None or v.working.specs != v.history.present)
    ]


def _drop_working(ds, e: Edit) -> None:
    """The burst's steps went into the dataset another way (a save, a submission) or were given up: its copy goes."""
    if e.working is not None:
        try:
            annotation.discard_working_copy(ds, e.choreography_id, e.working.annotator)
        except DatasetError as exc:
            e.errors.append(str(exc))
        e.working = None


def submitted(ds, e: Edit, revision: int) -> None:
    """Bookkeeping after Submit wrote ``revision`` with the present steps (the burst ends in it)."""
    _drop_working(ds, e)
    e.base_revision = revision
    e.history = e.history.mark_saved()
    e.last_message = f"submitted revision {revision} for review"


@dataclass(frozen=True)
class SaveContext:
    """What a save needs besides the steps: who, and where the dance sits on the grid (for its end time)."""

    annotator: str
    grid_times_s: np.ndarray | None
    offset_beat: int | None
    ask: str | None = None  # what editing this dance does that the editor agrees to first (see annotation.edit_warning)
    actor: SessionToken | None = None  # the signed-in session every write passes (None: a dataset without accounts)


def record_conflict(ds, e: Edit, exc: ConflictError) -> None:
    """Keep the refused edit and note the dance's current revision, for the user to merge, keep theirs or keep mine."""
    _page_stale()
    row, steps = current_revision(ds, e.choreography_id)
    e.conflict = Conflict(str(exc), int(row["revision"]), str(row["annotator"]), editing.specs_from_steps(steps))


def save(ds, e: Edit, ctx: SaveContext, comment: str) -> bool:
    """Write the present steps as a draft revision; on a conflict keep them and record the other revision."""
    return _write(ds, e, ctx, comment)


def _write(ds, e: Edit, ctx: SaveContext, comment: str) -> bool:
    try:
        rev = annotation.save_draft(
            ds,
            e.choreography_id,
            e.base_revision,
            e.history.present,
            ctx.annotator,
            comment,
            ctx.grid_times_s,
            ctx.offset_beat,
            actor=ctx.actor,
        )
    except ConflictError as exc:
        record_conflict(ds, e, exc)
        return False
    except DatasetError as exc:
        e.errors.append(str(exc))
        return False
    _drop_working(ds, e)
    _page_stale()
    e.base_revision = rev
    e.history = e.history.mark_saved()
    e.last_message = f"saved revision {rev}: {comment}"
    return True


def autosave_edit(ds, e: Edit, ctx: SaveContext, what: str, now_s: float | None = None) -> bool:
    """Keep one edit at once in the person's working copy; the burst becomes one revision when it ends (see end_burst).

    Closing the tab loses nothing (the copy is on disk), and the history holds one
    revision per burst rather than one per click; no revision is ever rewritten.
    """
    now = time.time() if now_s is None else now_s
    if e.working is not None and not annotation.same_person(e.working.annotator, ctx.annotator):
        end_burst(ds, e.choreography_id)  # the name changed mid-burst: the first person's edits are theirs
    if not e.history.dirty:  # undone back to the revision: nothing to keep
        _drop_working(ds, e)
        e.last_message = f"{what}: back to revision {e.base_revision}"
        return True
    edits = (e.working.edits if e.working is not None else ()) + (what,)
    wc = annotation.WorkingCopy(e.choreography_id, ctx.annotator, e.base_revision, e.history.present, edits, now)
    try:
        annotation.write_working_copy(ds, wc)
    except DatasetError as exc:
        e.errors.append(f"not kept: {exc}")
        return False
    e.working, e.working_ctx = wc, ctx
    n = len(edits)
    e.last_message = (
        f"kept: {what} ({n} edit{'s' if n != 1 else ''} since revision {e.base_revision}, "
        "saved as one revision when you pause, switch or press Save)"
    )
    return True


def _held(e: Edit, ctx: SaveContext, action: str, arg, before: Specs) -> bool:
    """Hold the edit and ask first: editing a dance that is not the editor's own draft, or padding a dance with
    waits."""
    if ctx.ask is not None and not e.consent:
        e.pending = Pending(action, arg, ctx.ask, True)
        return True
    if action == "do" and isinstance(arg, Place):
        total = sum(x.n_beats for x in before)
        if arg.beat > total:
            n = arg.beat - total
            e.pending = Pending(
                action,
                arg,
                f"Beat {arg.beat} is past the end of the dance (beat {total}): placing {arg.cau} there "
                f"adds {n} NIL wait{'s' if n != 1 else ''} before it.",
                False,
            )
            return True
    return False


def pending_text(p: Pending) -> str:
    """What the held edit would do, in words."""
    if p.action == "do":
        return describe(p.arg)
    if p.action in ("draft", "steps"):
        return str(p.arg[1])
    return "redo" if p.arg else "undo"


def answer(ds, cid: str, ctx: SaveContext, autosave: bool, yes: bool) -> None:
    """The editor's answer to the held edit's question: apply it (and, for a dance question, the next edits too), or
    drop it."""
    e = edit_of(cid)
    p, e.pending = e.pending, None
    if p is None:
        return
    if not yes:
        e.last_message = f"not done: {pending_text(p)}"
        return
    if p.for_dance:
        e.consent = True
    if p.action == "draft":
        accept_draft(ds, cid, ctx, autosave, *p.arg)
    elif p.action == "steps":
        take_steps(ds, cid, ctx, autosave, *p.arg)
    elif p.action == "do":
        do(ds, cid, p.arg, ctx, autosave, asked=not p.for_dance)
    else:
        undo(ds, cid, ctx, autosave, redo=bool(p.arg))


def accept_draft(ds, cid: str, ctx: SaveContext, autosave: bool, ops: tuple, comment: str) -> None:
    """Take a model's draft steps (``Place`` edits, the draft's first ``len(ops)``) into the dance, saved at once with
    the run named in ``comment``; the draft then offers only the steps after them."""
    e = edit_of(cid)
    e.errors.clear()
    if ctx.ask is not None and not e.consent:
        e.pending = Pending("draft", (ops, comment), ctx.ask, True)
        return
    # Taken (or refused below, each with its reason) whichever way the editor got here, at once or after agreeing:
    # a step left on offer could be placed a second time.
    draft = widgets.MODEL_DRAFT.of(cid)
    d = draft.get()
    if d and d["steps"][len(ops) :]:
        draft.set({**d, "steps": d["steps"][len(ops) :]})
    else:
        draft.pop()
    if _apply_steps(e, ops, comment, "draft step") and autosave and e.conflict is None and ctx.annotator:
        save(ds, e, ctx, comment)


def take_steps(ds, cid: str, ctx: SaveContext, autosave: bool, ops: tuple, comment: str) -> None:
    """Place several steps by one action (the suggestion strip's continuation): each is its own undo step, and with
    autosave they join the burst like any edit."""
    e = follow_newer(ds, cid)
    e.errors.clear()
    if ctx.ask is not None and not e.consent:
        e.pending = Pending("steps", (ops, comment), ctx.ask, True)
        return
    if _apply_steps(e, ops, comment, "suggested step") and autosave and e.conflict is None and ctx.annotator:
        autosave_edit(ds, e, ctx, comment)


def _apply_steps(e: Edit, ops: tuple, comment: str, what: str) -> bool:
    """Apply ``ops`` in order (a refused one is named in the errors, the others still go in); whether any went in."""
    h = e.history
    for op in ops:
        try:
            h = h.do(op)
        except EditError as exc:
            e.errors.append(f"{what} not taken: {describe(op)} ({exc})")
    if h is e.history:
        return False
    e.history = h
    e.last_message = comment
    if ops and isinstance(ops[-1], Place):
        widgets.AT_BEAT.set(editing.op_beat(h.states[h.cursor - 1], ops[-1], after=True))
    return True


def follow_newer(ds, cid: str) -> Edit:
    """This tab's edit of the dance, on the dance's newest revision when the tab holds nothing of its own.

    A click in the Edit view reruns only its fragment, not the page whose :func:`load` follows newer revisions: a tab
    with no unsaved edits would apply its next edit to the revision it showed before another person saved, and meet
    a conflict where none is due. So an edit first takes the newest revision (the page then runs again, to show it).
    The dataset's revision is compared first: the dance is read only when the dataset changed since the last look.
    """
    e = edit_of(cid)
    if e.history.dirty or e.working is not None or e.conflict is not None or e.pending is not None:
        return e
    now = ds.manifest().revision
    if widgets.FOLLOWED_AT.of(cid).get() == now:
        return e
    widgets.FOLLOWED_AT.of(cid).set(now)
    try:
        row, steps = current_revision(ds, cid)
    except DatasetError:
        return e  # the dance is gone: the page says so when it runs
    rev = int(row["revision"])
    if rev == e.base_revision:
        return e
    e = replace(e, base_revision=rev, history=History.start(editing.specs_from_steps(steps)), errors=[])
    e.last_message = f"took revision {rev} by {row['annotator']}, saved since this page showed the dance"
    widgets.EDIT.of(cid).set(e)
    widgets.PAGE_STALE.set(True)
    return e


def do(ds, cid: str, op: Op, ctx: SaveContext, autosave: bool, asked: bool = False) -> None:
    """Apply an edit (button callback); autosave writes it as a draft revision at once."""
    e = follow_newer(ds, cid)
    e.errors.clear()
    before = e.history.present
    if not asked and _held(e, ctx, "do", op, before):
        return
    try:
        e.history = e.history.do(op)
    except EditError as exc:
        e.errors.append(str(exc))
        return
    e.last_message = describe(op)
    if isinstance(op, Place):
        # The next CAU usually follows this one: move the beat cursor to the end of the step just placed.
        widgets.AT_BEAT.set(editing.placed_start(before, op) + op.n_beats)
    elif isinstance(op, editing.InsertNil):  # the wait went in at the cursor: stay on the step it moved, after the wait
        widgets.AT_BEAT.set(editing.op_beat(before, op) + op.count)
    if autosave and e.conflict is None and ctx.annotator:
        autosave_edit(ds, e, ctx, describe(op))


def undo(ds, cid: str, ctx: SaveContext, autosave: bool, redo: bool = False) -> None:
    e = edit_of(cid)
    e.errors.clear()
    if _held(e, ctx, "undo", redo, e.history.present):
        return
    label = e.history.redo_label if redo else e.history.undo_label
    try:
        e.history = e.history.redo() if redo else e.history.undo()
    except EditError as exc:
        e.errors.append(str(exc))
        return
    # The beat cursor goes back to where the undone (or redone) step was, as a text editor's caret does.
    h = e.history
    op = h.ops[h.cursor - 1] if redo else h.ops[h.cursor]
    widgets.AT_BEAT.set(editing.op_beat(h.states[h.cursor - 1] if redo else h.present, op, after=redo))
    e.last_message = f"{'redo' if redo else 'undo'}: {label}"
    if autosave and e.conflict is None and ctx.annotator and (e.history.dirty or e.working is not None):
        autosave_edit(ds, e, ctx, f"{'redo' if redo else 'undo'}: {label}")


def resolve(ds, cid: str, how: str, ctx: SaveContext) -> None:
    """End a conflict: 'merge' replays my unsaved edits onto their revision, 'mine' saves my steps over theirs, 'theirs'
    takes theirs."""
    e = edit_of(cid)
    c = e.conflict
    if c is None:
        return
    e.errors.clear()
    if how == "theirs":
        e.history = History.start(c.their_specs)
        e.base_revision, e.conflict = c.their_revision, None
        _drop_working(ds, e)
        _page_stale()
        e.last_message = f"took revision {c.their_revision} by {c.their_annotator}; your unsaved edits were dropped"
        return
    if how == "merge":
        ops = e.history.pending_ops()
        if ops is None:
            e.errors.append(
                "your edits since the last save went through undo, so they cannot be replayed; keep yours or theirs"
            )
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
