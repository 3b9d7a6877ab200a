"""Choreography revisions: which one is current, and appending new ones; history is never rewritten.

The current revision of a dance is its highest-numbered one: :func:`latest` for
every dance of a table, :func:`current_row` for one, :func:`current_revision`
with its steps from a dataset. Everything that needs "the dance as it is now"
asks here.

A save names the revision it was edited from. If someone else saved in the
meantime, the save is refused with :class:`~choreo.dataset.store.ConflictError` and
nothing is written; the caller shows the other revision and merges.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd

from choreo.dataset.accounts import PermissionDenied, authorize
from choreo.dataset.records import CHOREOGRAPHY_STATUSES, Choreography, Step
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import ConflictError, Dataset, DatasetError, utc_time
from choreo.dataset.timebase import step_start_beats

# Review workflow: which status may follow which.
TRANSITIONS: dict[str, tuple[str, ...]] = {
    "draft": ("draft", "submitted"),
    "submitted": ("draft", "submitted", "approved"),  # back to draft = sent back by a reviewer
    "approved": ("draft", "approved"),
}


@dataclass(frozen=True)
class StepSpec:
    """A step as an editor gives it: the CAU and its beats (start beats follow)."""

    cau: str
    n_beats: int


def latest_index(choreographies: pd.DataFrame) -> np.ndarray:
    """Index labels of the current (highest-numbered) revision row of every choreography in ``choreographies``."""
    if choreographies.empty:
        return choreographies.index.to_numpy()
    return choreographies.groupby("choreography_id", sort=False)["revision"].idxmax().to_numpy()


def latest(choreographies: pd.DataFrame) -> pd.DataFrame:
    """The current revision row of every choreography."""
    if choreographies.empty:
        return choreographies
    return choreographies.loc[latest_index(choreographies)].reset_index(drop=True)


def first_revisions(choreographies: pd.DataFrame) -> pd.DataFrame:
    """The first revision row of every choreography (who created it, and when)."""
    if choreographies.empty:
        return choreographies
    idx = choreographies.groupby("choreography_id", sort=False)["revision"].idxmin()
    return choreographies.loc[idx.to_numpy()].reset_index(drop=True)


def current_row(choreographies: pd.DataFrame, choreography_id: str) -> pd.Series | None:
    """The current (highest-numbered) revision row of one choreography, or None when it has no revision."""
    mine = choreographies[choreographies["choreography_id"] == choreography_id]
    if mine.empty:
        return None
    return mine.loc[mine["revision"].idxmax()]


def steps_of(steps: pd.DataFrame, choreography_id: str, revision: int) -> pd.DataFrame:
    sel = steps[(steps["choreography_id"] == choreography_id) & (steps["revision"] == revision)]
    return sel.sort_values("position").reset_index(drop=True)


def current_revision(ds: Dataset, choreography_id: str) -> tuple[pd.Series, pd.DataFrame]:
    """The current revision row of a choreography and its steps; DatasetError if it does not exist."""
    t = ds.read_tables(["choreographies", "steps"])
    row = current_row(t["choreographies"], choreography_id)
    if row is None:
        raise DatasetError(f"{ds.root}: choreography '{choreography_id}' does not exist")
    return row, steps_of(t["steps"], choreography_id, int(row["revision"]))


def find_dance(choreographies: pd.DataFrame, dance: str, where: object = "the dataset") -> str:
    """The choreography_id of the dance given by id or name; DatasetError when none is, or several are, so named."""
    if (choreographies["choreography_id"] == dance).any():
        return dance
    named = sorted(set(choreographies.loc[choreographies["name"] == dance, "choreography_id"].astype(str)))
    if not named:
        raise DatasetError(f"{where}: no dance '{dance}' (give its choreography_id or name)")
    if len(named) > 1:
        raise DatasetError(f"{where}: several dances are named '{dance}': {named}; give the choreography_id")
    return named[0]


def history_of(choreographies: pd.DataFrame, choreography_id: str) -> pd.DataFrame:
    """Every revision row of one choreography, in revision order."""
    mine = choreographies[choreographies["choreography_id"] == choreography_id]
    return mine.sort_values("revision").reset_index(drop=True)


def history(ds: Dataset, choreography_id: str) -> pd.DataFrame:
    """Every revision row of one choreography in ``ds``, in revision order."""
    return history_of(ds.read("choreographies"), choreography_id)


def person_key_of(name: str) -> str:
    from choreo.dataset.annotation import person_key  # the one definition of "the same person" (imports this module)

    return person_key(name)


def content_authors(choreographies: pd.DataFrame, steps: pd.DataFrame, choreography_id: str) -> dict[str, list[int]]:
    """Who authored or edited a dance: person key -> the revisions they wrote, review decisions left out.

    A review decision is a revision that follows a submitted one with the same steps and either approves it or
    sends it back (status draft, comment 'sent back: ...', as :func:`choreo.dataset.annotation.review` writes it):
    a reviewer who sent a dance back may review its next submission. Any other revision is authorship, a
    restore and an import included, whoever's dance it is. With accounts, nobody reviews a dance they authored.
    """
    h = history_of(choreographies, choreography_id)
    out: dict[str, list[int]] = {}
    prev = None
    for r in h.itertuples():
        decision = (
            prev is not None
            and str(prev.status) == "submitted"
            and (
                str(r.status) == "approved"
                or (str(r.status) == "draft" and str(r.comment if pd.notna(r.comment) else "").startswith("sent back:"))
            )
            and _same_steps(steps, choreography_id, int(prev.revision), int(r.revision))
        )
        if not decision:
            out.setdefault(person_key_of(str(r.annotator)), []).append(int(r.revision))
        prev = r
    return out


def _same_steps(steps: pd.DataFrame, choreography_id: str, a: int, b: int) -> bool:
    cols = ["cau", "n_beats"]
    sa, sb = steps_of(steps, choreography_id, a)[cols], steps_of(steps, choreography_id, b)[cols]
    return len(sa) == len(sb) and bool((sa.to_numpy() == sb.to_numpy()).all())


def make_steps(choreography_id: str, revision: int, specs: Sequence[StepSpec]) -> list[Step]:
    starts = step_start_beats([s.n_beats for s in specs])
    return [
        Step(
            choreography_id=choreography_id,
            revision=revision,
            position=i,
            cau=s.cau,
            start_beat=int(b),
            n_beats=int(s.n_beats),
        )
        for i, (s, b) in enumerate(zip(specs, starts))
    ]


def save_revision(
    ds: Dataset,
    choreography_id: str,
    base_revision: int,
    specs: Sequence[StepSpec],
    annotator: str,
    *,
    status: str | None = None,
    comment: str | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    actor: object = None,
    action: str | None = None,
) -> int:
    """Append a revision edited from ``base_revision``; returns the new revision number.

    ``actor`` must be allowed ``action`` (:func:`choreo.dataset.accounts.authorize`; by default the action the status
    written is: ``submit``, ``review`` for approved, else ``edit``). In a dataset with accounts the revision is
    recorded under the signed-in account's name and session, or the origin's.
    """
    # Writing a status is that action whatever the caller says: approving is reviewing, however it is called.
    act = {"submitted": "submit", "approved": "review"}.get(status or "") or action or "edit"
    writer = authorize(ds, actor, act, annotator)
    annotator = writer.name
    with ds.transaction(f"{choreography_id}: revision by {annotator}") as txn:
        ch = txn.read("choreographies")
        current = current_row(ch, choreography_id)
        if current is None:
            raise DatasetError(f"{ds.root}: choreography '{choreography_id}' does not exist")
        if int(current["revision"]) != base_revision:
            raise ConflictError(
                f"{choreography_id}: revision {int(current['revision'])} was saved by {current['annotator']} at "
                f"{current['created_at']} while you edited revision {base_revision}; your change was not saved. "
                f"Open revision {int(current['revision'])}, merge your edits into it, and save again."
            )
        if act == "review" and writer.account is not None:
            wrote = content_authors(ch, txn.read("steps"), choreography_id).get(person_key_of(writer.name))
            if wrote:
                raise PermissionDenied(
                    f"{choreography_id}: {writer.name} wrote revision{'s' if len(wrote) > 1 else ''} "
                    f"{', '.join(map(str, wrote))} of this dance; a reviewer who did not author or edit it reviews it"
                )
        new_status = status or str(current["status"])
        if new_status not in TRANSITIONS[str(current["status"])]:
            raise DatasetError(
                f"{choreography_id}: status cannot go from '{current['status']}' to '{new_status}'; allowed: "
                f"{TRANSITIONS[str(current['status'])]}"
            )
        rev = base_revision + 1
        row = Choreography(
            choreography_id=choreography_id,
            revision=rev,
            name=str(current["name"]),
            track_id=str(current["track_id"]),
            dance_type=str(current["dance_type"]),
            annotator=annotator,
            status=new_status,
            start_s=float(current["start_s"]) if start_s is None else start_s,
            end_s=(None if pd.isna(current["end_s"]) else float(current["end_s"])) if end_s is None else end_s,
            grid_offset_beat=None if pd.isna(current["grid_offset_beat"]) else int(current["grid_offset_beat"]),
            created_at=utc_time(),
            comment=comment,
            release_order=None if pd.isna(current["release_order"]) else int(current["release_order"]),
            session_id=writer.session_id,
        )
        txn.write("choreographies", pd.concat([ch, frame_from_records("choreographies", [row])], ignore_index=True))
        st = txn.read("steps")
        txn.write(
            "steps",
            pd.concat([st, frame_from_records("steps", make_steps(choreography_id, rev, specs))], ignore_index=True),
        )
    return rev


def create_choreography(
    ds: Dataset,
    choreography_id: str,
    name: str,
    track_id: str,
    annotator: str,
    specs: Sequence[StepSpec],
    *,
    start_s: float,
    end_s: float | None = None,
    status: str = "draft",
    comment: str | None = None,
    actor: object = None,
) -> Choreography:
    """Write revision 1 of a new choreography of ``track_id``, by ``actor`` where the dataset has accounts (see
    :func:`save_revision`); a status other than draft is a submission or a review of it."""
    if status not in CHOREOGRAPHY_STATUSES:
        raise DatasetError(f"unknown status '{status}'; use one of {CHOREOGRAPHY_STATUSES}")
    writer = authorize(ds, actor, {"submitted": "submit", "approved": "review"}.get(status, "create"), annotator)
    if writer.account is not None and status != "draft":
        raise PermissionDenied(
            f"{choreography_id}: a new dance starts as a draft where the dataset has accounts; submit it, and a "
            "reviewer who did not write it reviews it"
        )
    annotator = writer.name
    with ds.transaction(f"{choreography_id}: created by {annotator}") as txn:
        tracks = txn.read("tracks")
        hit = tracks[tracks["track_id"] == track_id]
        if hit.empty:
            raise DatasetError(f"{ds.root}: track '{track_id}' does not exist")
        ch = txn.read("choreographies")
        if (ch["choreography_id"] == choreography_id).any():
            raise ConflictError(f"{ds.root}: choreography '{choreography_id}' already exists; pick another id")
        row = Choreography(
            choreography_id=choreography_id,
            revision=1,
            name=name,
            track_id=track_id,
            dance_type=str(hit.iloc[0]["dance_type"]),
            annotator=annotator,
            status=status,
            start_s=start_s,
            end_s=end_s,
            grid_offset_beat=None,
            created_at=utc_time(),
            comment=comment,
            release_order=None,
            session_id=writer.session_id,
        )
        txn.write("choreographies", pd.concat([ch, frame_from_records("choreographies", [row])], ignore_index=True))
        st = txn.read("steps")
        txn.write(
            "steps",
            pd.concat([st, frame_from_records("steps", make_steps(choreography_id, 1, specs))], ignore_index=True),
        )
    return row


def restore_revision(
    ds: Dataset,
    choreography_id: str,
    base_revision: int,
    old_revision: int,
    annotator: str,
    end_s: float | None = None,
    actor: object = None,
) -> int:
    """Append a copy of ``old_revision``'s steps as a new revision (restoring never deletes). Its end time is
    ``end_s`` (where the steps end on the track's grid now), else the old revision's own. ``actor``: see
    :func:`save_revision`."""
    st = steps_of(ds.read("steps"), choreography_id, old_revision)
    if st.empty:
        raise DatasetError(f"{choreography_id}: revision {old_revision} has no steps or does not exist")
    specs = [StepSpec(str(r.cau), int(r.n_beats)) for r in st.itertuples()]
    if end_s is None:
        ch = ds.read("choreographies")
        old = ch[(ch["choreography_id"] == choreography_id) & (ch["revision"] == old_revision)]
        end_s = None if old.empty or pd.isna(old.iloc[0]["end_s"]) else float(old.iloc[0]["end_s"])
    return save_revision(
        ds,
        choreography_id,
        base_revision,
        specs,
        annotator,
        status="draft",
        comment=f"restored revision {old_revision}",
        end_s=end_s,
        actor=actor,
        action="restore",
    )
