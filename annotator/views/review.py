"""The Review & history view: submit's other half (another person approves or sends back with a comment), every
revision with who, when and what changed, and any of them restored as a new revision."""

from __future__ import annotations

import pandas as pd
import streamlit as st

from choreo.annotator import session, widgets
from choreo.annotator.text import plain
from choreo.annotator.views.dance import submit_button
from choreo.dataset import annotation, editing
from choreo.dataset.choreography import content_authors, current_row, history_of, restore_revision, steps_of
from choreo.dataset.store import DatasetError


def _may_not_review(t, cid: str, ctx: session.SaveContext) -> str | None:
    """Why the signed-in account gets no review buttons on this dance (its role; it wrote some of the dance), or None.

    Only what the page offers: :func:`decide` is refused by the dataset layer on the same grounds."""
    s = ctx.actor
    if s is None:
        return None
    if not s.account.may("review"):
        return (
            f"A reviewer approves this submission or sends it back; {s.account.name} is signed in as "
            f"{'an' if s.account.role[0] in 'aeiou' else 'a'} {s.account.role}."
        )
    wrote = content_authors(t["choreographies"], t["steps"], cid).get(annotation.person_key(s.account.name))
    if wrote:
        return (
            f"{s.account.name} wrote revision{'s' if len(wrote) > 1 else ''} {', '.join(map(str, wrote))} of this "
            "dance: a reviewer who did not author or edit it approves it or sends it back."
        )
    return None


def decide(ds, cid: str, base_revision: int, ctx: session.SaveContext, approve: bool, comment: str) -> int:
    """Approve or send back revision ``base_revision`` as the person of ``ctx`` (their session, with accounts); the
    dataset layer refuses who may not (:class:`~choreo.dataset.accounts.PermissionDenied`)."""
    return annotation.review(ds, cid, base_revision, ctx.annotator, approve, comment, actor=ctx.actor)


def _submit_here(ds, cur, e: session.Edit, ctx: session.SaveContext) -> None:
    """Submit from here too, with a comment for the reviewer."""
    c1, c2 = st.columns([3, 1])
    comment = c1.text_input("Comment for the reviewer", key="submit_comment", placeholder="what to look at (optional)")
    with c2:
        st.write("")
        submit_button(ds, cur, e, ctx, key="review_submit", comment=comment)
    if e.history.dirty:
        st.caption("Your unsaved edits go in with the submission.")


def review_view(ds, t, row, e: session.Edit, ctx: session.SaveContext) -> None:
    cid = e.choreography_id
    hist = history_of(t["choreographies"], cid)
    cur = current_row(t["choreographies"], cid)
    st.markdown(
        f"**Status: {plain(cur['status'])}** (revision {int(cur['revision'])} by {plain(cur['annotator'])} at "
        f"{plain(cur['created_at'])})"
    )
    if cur["status"] == "draft" or e.history.dirty:
        _submit_here(ds, cur, e, ctx)
    if cur["status"] == "submitted":
        why_not = _may_not_review(t, cid, ctx)
        if why_not:
            st.info(plain(why_not))
        elif not ctx.annotator:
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
                        new = decide(ds, cid, int(cur["revision"]), ctx, approve, comment)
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
                new = restore_revision(ds, cid, revs[-1], int(pick), ctx.annotator, end_s, actor=ctx.actor)
            except DatasetError as exc:
                st.error(plain(exc))
            else:
                widgets.EDIT.of(cid).pop()
                st.success(f"restored revision {pick} as revision {new}")
                st.rerun()
