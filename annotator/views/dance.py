"""What every view of a dance shares: its caption, its length in beats, the track's audio, and the page's list of the
track's dances (which an Edit click checks, since it reruns only its fragment)."""

from __future__ import annotations

import pandas as pd
import streamlit as st

from choreo.annotator import session, state, widgets
from choreo.annotator.text import plain


def audio(tr: pd.Series, start_s: float) -> None:
    """The track's audio from ``start_s`` [s] (``st.audio``, which starts on a whole second; see the player)."""
    ds = state.dataset()
    if not isinstance(tr["sha256"], str) or not ds.resolve(str(tr["path"])).exists():
        st.caption("no audio file for this track")
        return
    data, fmt = state.player_audio(str(ds.root), str(tr["path"]), str(tr["sha256"]))
    st.audio(data, format=fmt, start_time=float(max(0.0, start_s)))


def dance_caption(row, e: session.Edit, place, grid, grid_note: str) -> str:
    """The line under a dance's figure (Markdown, its names escaped): revision, who, steps, where it sits."""
    specs = e.history.present
    rev = int(row["revision"])
    return (
        f"{plain(row['choreography_id'])} - revision {rev} by {plain(row['annotator'])} ({plain(row['status'])})"
        + (f", editing from revision {e.base_revision}" if e.base_revision != rev else "")
        + f" - {len(specs)} steps, {budget_of(specs)} beats"
        + (
            f" - dance beat 0 = grid beat {place.offset_beat} at {grid.times_s[place.offset_beat]:.2f} s "
            f"({plain(place.how)})"
            if place
            else ""
        )
        + (f" - {plain(grid_note)}" if grid_note else "")
    )


def list_dances(track_id: str, ids: list[str], revision: int) -> None:
    """Record the dances the page offers on ``track_id``, read from the dataset at ``revision``."""
    widgets.DANCES_LISTED.set({"track": track_id, "ids": sorted(ids), "revision": revision})


def dance_list_stale(track_id: str) -> bool:
    """Someone else created a dance on this track since the page listed them.

    A click in the Edit view reruns only its fragment, so the Dance selector above it would not
    offer the new dance until the page next runs in full. Only the list is compared: another
    person's revisions of a listed dance leave it alone (they are met, if at all, by the
    conflict check when this person saves).
    """
    listed = widgets.DANCES_LISTED.get()
    if not listed or listed["track"] != track_id:
        return False
    rev = state.revision()
    if rev == listed["revision"]:
        return False
    if state.dances_on(track_id) == listed["ids"]:
        listed["revision"] = rev  # the dataset changed elsewhere: no need to look again until it changes more
        return False
    return True


def budget_of(specs) -> int:
    """The dance's length [beats]: its steps' beats summed."""
    return int(sum(s.n_beats for s in specs))


def submit_button(ds, row, e: session.Edit, ctx: session.SaveContext, key: str, comment: str = "") -> None:
    """*Submit for review*: the dance as this tab shows it (unsaved edits included) becomes a submitted revision,
    with ``comment`` (blank: "submitted for review"); a conflict goes to the conflict box."""
    from choreo.dataset import annotation
    from choreo.dataset.store import ConflictError, DatasetError

    if st.button(
        "Submit for review",
        key=key,
        disabled=not (ctx.annotator and e.conflict is None and e.history.present)
        or row["status"] == "submitted"
        and not e.history.dirty,
    ):
        try:
            new = annotation.submit(
                ds,
                e.choreography_id,
                e.base_revision,
                e.history.present,
                ctx.annotator,
                comment=comment.strip() or None,
                grid_times_s=ctx.grid_times_s,
                offset_beat=ctx.offset_beat,
                actor=ctx.actor,
            )
        except ConflictError as exc:
            session.record_conflict(ds, e, exc)
            st.rerun()
        except DatasetError as exc:
            st.error(plain(exc))
        else:
            session.submitted(ds, e, new)
            st.rerun()
