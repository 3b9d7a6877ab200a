"""The conflict box: a save refused because someone saved the dance in between; both versions, the difference, and
the three ways out (merge, keep mine, take theirs)."""

from __future__ import annotations

import streamlit as st

from choreo.annotator import session
from choreo.annotator.text import plain
from choreo.dataset import editing


def conflict_box(ds, e: session.Edit, ctx: session.SaveContext) -> None:
    c = e.conflict
    st.error(f"Not saved: {plain(c.message)}")
    mine, theirs = e.history.present, c.their_specs
    m1, m2 = st.columns(2)
    m1.markdown(f"**Yours** ({len(mine)} steps, unsaved)")
    m1.code(" ".join(s.cau for s in mine) or "(empty)", language=None)
    m2.markdown(f"**Revision {c.their_revision} by {plain(c.their_annotator)}** ({len(theirs)} steps)")
    m2.code(" ".join(s.cau for s in theirs) or "(empty)", language=None)
    st.caption(
        "From theirs to yours: " + plain(editing.diff_text(theirs, mine, limit=5))
        if theirs != mine
        else "Your steps and theirs are the same; any way out keeps them once."
    )
    b = st.columns(3)
    b[0].button(
        "Merge: replay my edits onto theirs",
        key="merge",
        type="primary",
        on_click=session.resolve,
        args=(ds, e.choreography_id, "merge", ctx),
    )
    b[1].button(
        "Keep mine (theirs stays in the history)",
        key="keep_mine",
        on_click=session.resolve,
        args=(ds, e.choreography_id, "mine", ctx),
    )
    b[2].button(
        "Take theirs (drop my unsaved edits)",
        key="take_theirs",
        on_click=session.resolve,
        args=(ds, e.choreography_id, "theirs", ctx),
    )
