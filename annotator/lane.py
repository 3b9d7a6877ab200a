"""The Edit view's steps lane: a browser component that draws the dance's steps on the beat grid and edits them in
the browser at once (click, drag, keys); each edit then goes to the server in the background, in order, where it is
applied as the Edit buttons apply theirs.

The browser holds every edit the server has not acknowledged and sends them all, with a sequence number each, as one
state value (``lane``) after every change::

    {"sid": "<cid>:<random>", "edits": [{"seq": 7, "rev": 3, "op": {...}}, ...], "cursor": 12, "moved": true,
     "sel": [2, 4] | None}

Streamlit keeps only a widget's newest value, so a burst of edits sent while the server was busy arrives whole in
the next run. The server applies the edits it has not seen (``seq`` past its acknowledgement), stops at the first
it refuses and drops the rest (they were made on a dance that did not come to be), and answers with the dance as it
is now and the acknowledgement ``{"sid", "seq", "refused": {"seq", "reason"} | None}``. The browser then shows the
server's dance with its own still-unacknowledged edits replayed on it; a refused edit is undone on screen with its
reason.

Edits name the steps they act on by their first beat and their CAUs (never by position alone), so an edit made on a
dance that changed meanwhile (another person's revision taken in, a button's edit) is applied only where its steps
still are, and refused otherwise. The browser's own copy of :func:`choreo.dataset.editing.apply` (lane.js) is
tested against this one.
"""

from __future__ import annotations

from importlib import resources
from typing import Any

import numpy as np
import streamlit as st

from choreo.annotator import session, widgets
from choreo.annotator.twin_charts import MUSIC_META
from choreo.dataset import editing
from choreo.dataset.editing import Delete, EditError, InsertNil, Move, Op, Place, Replace, Specs
from choreo.dataset.music.placement import extend_beat_times

LANE_KEY = "steps_lane"  # the component's key: its state is st.session_state[LANE_KEY]["lane"]
HISTORY_WINDOW = 12  # undo states sent each side of the present: the browser's undo shows at once this far
MAX_BEAT = 100000  # the largest dance beat an edit may name, as the Edit view's beat field allows
PAST_END_BEATS = 32  # dance beats drawn past the dance's end (or the cursor), where a click can place or pad


def _asset(name: str) -> str:
    return resources.files("choreo.annotator").joinpath("assets", name).read_text(encoding="utf-8")


_component = st.components.v2.component(
    "choreo.steps_lane", html="<div class='lane-root'></div>", css=_asset("lane.css"), js=_asset("lane.js")
)


# -- the edits the browser sends ----------------------------------------------------------------------------------


def _step_starting_at(specs: Specs, beat: int) -> int | None:
    """The index of the step whose first beat is ``beat`` (``len(specs)`` for the dance's end), else None."""
    starts = editing.step_start_beats([x.n_beats for x in specs]) if specs else np.zeros(0, int)
    total = int(sum(x.n_beats for x in specs))
    if beat == total:
        return len(specs)
    hit = np.flatnonzero(starts == beat)
    return int(hit[0]) if hit.size else None


def _run_at(specs: Specs, beat: int, steps: list) -> int:
    """The first index of the run of ``steps`` ([[cau, n_beats], ...]) that starts at dance beat ``beat``; raises
    :class:`EditError` when the dance has no such run there (it changed since the browser showed it)."""
    k = _step_starting_at(specs, int(beat))
    want = [(str(c), int(n)) for c, n in steps]
    if not want:
        raise EditError("the edit names no steps")
    have = [(x.cau, x.n_beats) for x in specs[k : k + len(want)]] if k is not None else []
    if have != want:
        names = ", ".join(c for c, _ in want)
        raise EditError(f"{names} at beat {beat} is no longer there (the dance changed); nothing was done")
    return int(k)  # k is not None here: ``have`` matched a non-empty ``want``


def lane_op(specs: Specs, op: dict) -> Op:
    """The edit a lane message describes, resolved on the dance as it is now (``specs``); raises
    :class:`EditError` with the reason when it does not apply. Kinds: place, nil, delete, move, resize."""
    kind = op.get("kind")
    for key in ("beat", "to_beat", "n", "to_n"):  # a crafted message: a beat of 1e9 would pad the dance with 1e9 waits
        v = op.get(key)
        if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= MAX_BEAT):
            raise EditError(
                f"a malformed edit from the browser ({kind}: {key} {v!r} is not a whole number 0-{MAX_BEAT})"
            )
    try:
        if kind == "place":
            return Place(str(op["cau"]), int(op["n"]), int(op["beat"]))
        if kind == "nil":  # a wait at the beat: before the step there, as Insert NIL does
            beat, counts = int(op["beat"]), [x.n_beats for x in specs]
            if beat >= sum(counts):
                return InsertNil(len(specs))
            k = editing.step_at_beat(editing.step_start_beats(counts), counts, beat)
            return InsertNil(len(specs) if k is None else int(k))
        if kind == "delete":
            k = _run_at(specs, int(op["beat"]), op["steps"])
            return Delete(k, k + len(op["steps"]))
        if kind == "move":
            k = _run_at(specs, int(op["beat"]), op["steps"])
            to = _step_starting_at(specs, int(op["to_beat"]))
            if to is None:
                raise EditError(f"no step starts at beat {op['to_beat']} any more (the dance changed)")
            return Move(k, k + len(op["steps"]), to)
        if kind == "resize":
            k = _run_at(specs, int(op["beat"]), [[op["cau"], op["n"]]])
            return Replace(k, k + 1, str(op["cau"]), int(op["to_n"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise EditError(f"a malformed edit from the browser ({kind}: {exc})") from exc
    raise EditError(f"an edit of unknown kind {kind!r}")


def _refusal(ds, cid: str, ctx: session.SaveContext) -> str:
    """Why no edit can apply now ('' when one can)."""
    e = session.follow_newer(ds, cid)  # a tab with nothing unsaved edits the newest revision, never a stale one
    if not ctx.annotator:
        return "enter your name (or sign in) to edit"
    if e.conflict is not None:
        return "another person saved this dance: settle the conflict above first"
    if e.pending is not None:
        return "answer the question under the Edit buttons first"
    return ""


def _apply_one(ds, cid: str, ctx: session.SaveContext, autosave: bool, op: dict) -> str:
    """Apply one lane edit as the buttons do (:func:`session.do`, :func:`session.undo`); '' or why it was refused."""
    why = _refusal(ds, cid, ctx)
    if why:
        return why
    kind = op.get("kind")
    if kind in ("undo", "redo"):
        session.undo(ds, cid, ctx, autosave, redo=kind == "redo")
    else:
        try:
            edit = lane_op(session.edit_of(cid).history.present, op)
        except EditError as exc:
            return str(exc)
        session.do(ds, cid, edit, ctx, autosave)
    e = session.edit_of(cid)
    if e.pending is not None:  # held for the editor's answer: not done yet, the question says what it would do
        return f"{e.pending.question} Answer below."
    if e.errors:
        return e.errors[-1]
    return ""


def on_lane(ds, cid: str, ctx: session.SaveContext, autosave: bool) -> None:
    """The lane's state changed (runs before the fragment): apply the edits not yet acknowledged, in order, then take
    the browser's cursor and selection."""
    value = (st.session_state.get(LANE_KEY) or {}).get("lane") or {}
    sid = str(value.get("sid") or "")
    if not sid.startswith(f"{cid}:"):
        return  # sent for another dance (the lane was showing it when the message left)
    ack_slot = widgets.LANE_ACK.of(cid)
    ack = ack_slot.get()
    if ack is None or ack["sid"] != sid:
        ack = {"sid": sid, "seq": 0, "refused": None}
    refused = False
    for ed in sorted(value.get("edits") or [], key=lambda d: int(d.get("seq", 0))):
        seq = int(ed.get("seq", 0))
        if seq <= ack["seq"]:
            continue
        ack = {**ack, "seq": seq}
        if refused:
            continue  # made on the refused edit's dance: dropped with it
        why = _apply_one(ds, cid, ctx, autosave, ed.get("op") or {})
        if why:
            refused = True
            ack = {**ack, "refused": {"seq": seq, "reason": why}}
    ack_slot.set(ack)
    if refused:
        return  # the browser's cursor and selection were those after the refused edit
    specs = session.edit_of(cid).history.present
    cursor = value.get("cursor")
    if value.get("moved") and isinstance(cursor, int) and 0 <= cursor <= 100000:  # put there by the person
        widgets.AT_BEAT.set(cursor)
    sel = value.get("sel")
    if isinstance(sel, list) and len(sel) == 2 and all(isinstance(v, int) for v in sel):
        lo, hi = sorted(sel)
        if 0 <= lo <= hi < len(specs):
            widgets.RUN_FROM.set(lo)
            widgets.RUN_TO.set(hi)
            widgets.MOVE_TO.set(min(len(specs), hi + 1) if lo > 0 else len(specs))
    widgets.LANE_SEL.of(cid).set(sel if isinstance(sel, list) else None)


# -- what the browser is given ------------------------------------------------------------------------------------


def _specs_json(specs: Specs) -> list[list]:
    return [[x.cau, int(x.n_beats)] for x in specs]


def lane_data(e: session.Edit, grid, place, ctx: session.SaveContext, warnings, axis: str) -> dict[str, Any]:
    """The lane's data: the dance and its undo window, the dance beats' times [s] and downbeats, the cursor, the
    palette's CAU, the acknowledgement, the model draft and what the ruler counts."""
    cid, h = e.choreography_id, e.history
    specs = h.present
    total = int(sum(x.n_beats for x in specs))
    cursor = int(widgets.AT_BEAT.get())
    offset = int(place.offset_beat)
    # Dance beat b is grid beat offset + b; past the grid's end (a dance may run past the music) its last period.
    n = max(total, cursor, len(grid.times_s) - 1 - offset) + PAST_END_BEATS
    beats = extend_beat_times(np.asarray(grid.times_s[offset:], dtype=float), n)
    in_bar = np.asarray(grid.beat_in_bar[offset:], dtype=int)
    down = np.concatenate([in_bar == 1, np.zeros(max(0, n + 1 - in_bar.size), bool)])[: n + 1]
    lo = max(0, h.cursor - HISTORY_WINDOW)
    hi = min(len(h.states), h.cursor + HISTORY_WINDOW + 1)
    cau = widgets.PALETTE_CAU.get()
    why = ""
    if not ctx.annotator:
        why = "enter your name (or sign in) to edit"
    elif e.conflict is not None:
        why = "settle the conflict above to edit"
    flags: dict[int, list[str]] = {}
    for w in warnings:
        if w.position is not None:
            flags.setdefault(int(w.position), []).append(str(w.message))
    draft = widgets.MODEL_DRAFT.of(cid).get()
    return {
        "cid": cid,
        "rev": int(e.base_revision),
        "steps": _specs_json(specs),
        "hist": {
            "states": [_specs_json(s) for s in h.states[lo:hi]],
            "cursor": h.cursor - lo,
            "more_back": lo > 0,
            "more_forward": hi < len(h.states),
        },
        "beats": [round(float(t), 4) for t in beats],
        "down": [bool(d) for d in down],
        "bar_of": [int(b) for b in _bar_numbers(down)],
        "cursor": cursor,
        "sel": widgets.LANE_SEL.of(cid).get(),
        "cau": cau if cau else None,
        "n": 1 if cau == "NIL" else int(widgets.STEP_BEATS.get()),
        "places": bool(widgets.CLICK_PLACES.get()),
        "can": not why,
        "why": why,
        "ack": widgets.LANE_ACK.of(cid).get(),
        "draft": [[str(c), int(b), int(k)] for c, b, k in draft["steps"]] if draft else None,
        "warn": {str(k): v for k, v in flags.items()},
        "axis": axis,
        "music_meta": MUSIC_META,
    }


def _bar_numbers(down: np.ndarray) -> np.ndarray:
    """Per dance beat, the bar it is in (1 for the first bar; beats before the first downbeat are bar 0)."""
    return np.cumsum(np.asarray(down, dtype=int))


def steps_lane(ds, e: session.Edit, ctx: session.SaveContext, grid, place, warnings, autosave: bool, axis: str):
    """Draw the lane for the dance being edited (the fragment's part under the music chart)."""
    cid = e.choreography_id
    _component(
        key=LANE_KEY,
        data=lane_data(e, grid, place, ctx, warnings, axis),
        on_lane_change=lambda: on_lane(ds, cid, ctx, autosave),
    )
