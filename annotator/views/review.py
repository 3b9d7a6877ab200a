"""The Review & history view: submit's other half (another person approves or sends back with a comment), every
revision with who, when and what changed, and any of them restored as a new revision."""

from __future__ import annotations

import pandas as pd
import streamlit as st

from choreo.annotator import session, widgets
from choreo.annotator.text import plain
from choreo.dataset import annotation, editing
from choreo.dataset.choreography import current_row, history_of, restore_revision, steps_of
from choreo.dataset.store import DatasetError


def review_view(ds, t, row, e: session.Edit, ctx: session.SaveContext) -> None:
    cid = e.choreography_id
    hist = history_of(t["choreographies"], cid)
    cur = current_row(t["choreographies"], cid)
    st.markdown(
        f"**Status: {plain(cur['status'])}** (revision {int(cur['revision'])} by {plain(cur['annotator'])} at "
        f"{plain(cur['created_at'])})"
    )
    if cur["status"] == "submitted":
        if not ctx.annotator:
            st.info("Enter your name in the sidebar to review.")
        elif annotation.same_person(ctx.annotator, str(cur["annotator"])):
            st.info(
                f"You submitted this revision; a reviewer other than {plain(ctx.annotator)} approves it or sends it "
                "back."
            )
        else:
            comment = st.text_input(
                "Reviewer's comment", key="review_comment", placeholder="what to change (needed to send back)"
            )
            r1, r2 = st.columns(2)
            for label, approve, col in (("Approve", True, r1), ("Send back to draft", False, r2)):
                if col.button(label, key=f"review_{approve}", type="primary" if approve else "secondary"):
                    try:
                        new = annotation.review(ds, cid, int(cur["revision"]), ctx.annotator, approve, comment)
                    except DatasetError as exc:
                        st.error(plain(exc))
                    else:
                        e.base_revision = new
                        st.success(f"revision {new}: {'approved' if approve else 'sent back'}")
                        st.rerun()
    rows = []
    prev: tuple = ()
    for r in hist.itertuples():
        specs = editing.specs_from_steps(steps_of(t["steps"], cid, int(r.revision)))
        rows.append(
            {
                "revision": int(r.revision),
                "who": r.annotator,
                "when": r.created_at,
                "status": r.status,
                "comment": r.comment if isinstance(r.comment, str) else "",
                "steps": len(specs),
                "what changed": "first revision"
                if r.revision == hist["revision"].min()
                else editing.diff_text(prev, specs),
            }
        )
        prev = specs
    st.markdown("**Revision history**")
    st.dataframe(pd.DataFrame(rows[::-1]), hide_index=True, width="stretch", key="history_table")
    revs = [int(r["revision"]) for r in rows]
    pick = st.selectbox("Look at revision", revs[::-1], key="history_pick")
    old = editing.specs_from_steps(steps_of(t["steps"], cid, int(pick)))
    st.code(" ".join(s.cau for s in old) or "(no steps)", language=None)
    if pick != revs[-1]:
        st.caption(
            "Against the current revision: "
            + plain(editing.diff_text(old, editing.specs_from_steps(steps_of(t["steps"], cid, revs[-1])), limit=6))
        )
        if st.button(
            f"Restore revision {pick}",
            key="restore",
            disabled=not ctx.annotator or e.history.dirty,
            help="Appends a copy of it as a new draft revision; nothing is deleted",
        ):
            try:
                end_s = annotation.end_time_s(ctx.grid_times_s, ctx.offset_beat, old)
                new = restore_revision(ds, cid, revs[-1], int(pick), ctx.annotator, end_s)
            except DatasetError as exc:
                st.error(plain(exc))
            else:
                widgets.EDIT.of(cid).pop()
                st.success(f"restored revision {pick} as revision {new}")
                st.rerun()
