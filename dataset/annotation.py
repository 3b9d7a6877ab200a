"""What an annotator writes: new dances, drafts, working copies, submission and review.

Every function goes through :mod:`choreo.dataset.choreography` or a store transaction,
so each save is one atomic revision and a save edited from an older revision is
refused with :class:`~choreo.dataset.store.ConflictError` (nothing is overwritten).
Review follows :data:`choreo.dataset.choreography.TRANSITIONS`; a reviewer must be
someone other than the annotator who submitted.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd

from choreo.dataset.accounts import PermissionDenied, authorize
from choreo.dataset.choreography import StepSpec, current_row, first_revisions, make_steps, save_revision, steps_of
from choreo.dataset.editing import Specs, specs_from_steps
from choreo.dataset.music.placement import dance_beat_times
from choreo.dataset.records import Choreography
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import ConflictError, Dataset, DatasetError, utc_time


def annotator_slug(name: str) -> str:
    """A name as it may appear in a key: ASCII letters, digits and '-'. A name written without any (李娜, Ольга) gets
    a short hash of itself instead, the same for the same person (see person_key)."""
    slug = re.sub(r"[^A-Za-z0-9]+", "-", name.strip()).strip("-")
    if not slug:
        if not any(ch.isalnum() for ch in name):
            raise DatasetError(f"annotator name {name!r} has no letters or digits")
        slug = "p" + hashlib.sha256(person_key(name).encode()).hexdigest()[:8]
    return slug[:40]


def check_annotator(name: str) -> str:
    name = (name or "").strip()
    if not name:
        raise DatasetError("enter your name in the sidebar first: every revision records who wrote it")
    if len(name) > 80:
        raise DatasetError("an annotator name is at most 80 characters")
    return name


def person_key(name: str) -> str:
    """A name as compared between people: case and runs of spaces do not tell two people apart ("ana  ruiz" is "Ana
    Ruiz")."""
    return " ".join(str(name or "").split()).casefold()


def same_person(a: str, b: str) -> bool:
    return person_key(a) == person_key(b)


def creators(choreographies: pd.DataFrame) -> dict[str, str]:
    """Who created each dance (the annotator of its first revision), by choreography_id."""
    if choreographies.empty:
        return {}
    first = first_revisions(choreographies)
    return dict(zip(first["choreography_id"].astype(str), first["annotator"].astype(str)))


def edit_warning(status: str, creator: str, editor: str) -> str | None:
    """What editing this dance does that its editor should agree to first, or None when it is the editor's own draft.

    An edit saves a draft revision, so a submitted or approved dance goes back to draft;
    a dance someone else created gets revisions under the editor's name.
    """
    other = not same_person(creator, editor)
    whose = f"{creator}'s" if other else "your"
    if status in ("submitted", "approved"):
        return (
            f"This sends {whose} {status} dance back to draft"
            + (" (its review starts again)" if status == "approved" else "")
            + "."
        )
    if other:
        return f"This is {creator}'s dance: your edits become revisions of it under your name."
    return None


NAME_MAX = 120  # characters of a dance's name


def check_dance_name(name: str | None, taken: set[str]) -> str | None:
    """``name`` stripped (None when blank), or DatasetError saying what is wrong with it."""
    name = (name or "").strip()
    if not name:
        return None
    if any(ord(c) < 32 or 127 <= ord(c) < 160 for c in name):
        raise DatasetError(f"the dance's name {name!r} holds control characters")
    if len(name) > NAME_MAX:
        raise DatasetError(f"the dance's name is {len(name)} characters long; at most {NAME_MAX}")
    if name in taken:
        raise DatasetError(f"another dance is already called {name!r}: choose another name")
    return name


def new_dance(
    ds: Dataset,
    track_id: str,
    annotator: str,
    grid_times_s: np.ndarray,
    start_beat: int,
    specs: Sequence[StepSpec] = (),
    comment: str | None = "new dance",
    actor: object = None,
    name: str | None = None,
) -> Choreography:
    """Revision 1 of a new draft dance of ``track_id`` starting on grid beat ``start_beat``.

    ``name``: what the dance is called (its id is made from the track and the person either way); None or blank: the
    id. A name holds no control characters, at most :data:`NAME_MAX` characters, and no other dance has it as name or
    id.

    ``actor``: who may (:func:`choreo.dataset.accounts.authorize`); with accounts, a signed-in session whose account's
    name the dance is created under (``annotator`` may then be empty)."""
    writer = authorize(ds, actor, "create", annotator)
    annotator = writer.name
    t = np.asarray(grid_times_s, dtype=float)
    if not 0 <= start_beat < t.size:
        raise DatasetError(f"start beat {start_beat} is outside the grid's {t.size} beats")
    # A dance always has a step (the validator requires one): a new one begins with a one-beat wait.
    specs = tuple(specs) or (StepSpec("NIL", 1),)
    end_s = float(dance_beat_times(t, start_beat, sum(s.n_beats for s in specs))[-1])
    with ds.transaction(f"new dance of {track_id} by {annotator}") as txn:
        tracks = txn.read("tracks")
        hit = tracks[tracks["track_id"] == track_id]
        if hit.empty:
            raise DatasetError(f"{ds.root}: track '{track_id}' does not exist")
        dt = str(hit.iloc[0]["dance_type"])
        ch = txn.read("choreographies")
        taken = set(ch["choreography_id"].astype(str)) | set(ch["name"].astype(str))
        base = f"DANCE_{dt}_{track_id}_{annotator_slug(annotator)}"
        cid, n = base, 1
        while cid in taken:
            n += 1
            cid = f"{base}_{n}"
        name = check_dance_name(name, taken) or cid
        row = Choreography(
            choreography_id=cid,
            revision=1,
            name=name,
            track_id=track_id,
            dance_type=dt,
            annotator=annotator,
            status="draft",
            start_s=float(t[start_beat]),
            end_s=end_s,
            grid_offset_beat=int(start_beat),
            created_at=utc_time(),
            comment=comment,
            release_order=None,
            session_id=writer.session_id,
        )
        txn.write("choreographies", pd.concat([ch, frame_from_records("choreographies", [row])], ignore_index=True))
        txn.write(
            "steps",
            pd.concat([txn.read("steps"), frame_from_records("steps", make_steps(cid, 1, specs))], ignore_index=True),
        )
    return row


def end_time_s(grid_times_s: np.ndarray | None, offset_beat: int | None, specs: Sequence[StepSpec]) -> float | None:
    """Where the steps end on the grid when the dance starts at grid beat ``offset_beat`` (None without a grid)."""
    if grid_times_s is None or offset_beat is None or not specs:
        return None
    return float(dance_beat_times(grid_times_s, offset_beat, sum(s.n_beats for s in specs))[-1])


def save_draft(
    ds: Dataset,
    choreography_id: str,
    base_revision: int,
    specs: Sequence[StepSpec],
    annotator: str,
    comment: str,
    grid_times_s: np.ndarray | None = None,
    offset_beat: int | None = None,
    actor: object = None,
) -> int:
    """Append the edited steps as a draft revision; its end time follows from the grid when one is given.

    ``actor``: see :func:`new_dance`; a colleague's dance may be edited (the revision is the editor's)."""
    if not specs:
        raise DatasetError(
            f"{choreography_id}: a dance keeps at least one step; insert a NIL wait before deleting the last one"
        )
    return save_revision(
        ds,
        choreography_id,
        base_revision,
        specs,
        annotator,  # checked by authorize
        status="draft",
        comment=comment,
        end_s=end_time_s(grid_times_s, offset_beat, specs),
        actor=actor,
        action="edit",
    )


BURST_IDLE_S = 60.0  # a burst of autosaved edits ends after this long without an edit (CHOREO_BURST_IDLE_S overrides)


def burst_idle_s() -> float:
    """How long [s] a burst of autosaved edits may rest before it is committed as one revision."""
    raw = os.environ.get("CHOREO_BURST_IDLE_S")
    try:
        return max(0.0, float(raw)) if raw else BURST_IDLE_S
    except ValueError:
        raise DatasetError(f"CHOREO_BURST_IDLE_S={raw!r} is not a number of seconds") from None


@dataclass(frozen=True)
class WorkingCopy:
    """One person's autosaved edits of one dance since its revision ``base_revision``, not yet a revision.

    Autosave writes every edit here at once (closing the tab loses nothing) and the
    burst becomes ONE revision when it ends (:func:`commit_working_copy`), so the
    history holds a revision per sitting rather than per click and no revision is
    ever rewritten or dropped. Only its author sees it: it is kept per person.
    """

    choreography_id: str
    annotator: str
    base_revision: int
    specs: Specs
    edits: tuple[str, ...]  # what each edit did, oldest first (the revision's comment names them)
    updated_at_s: float  # time.time() of the last edit [s since the epoch]

    def comment(self) -> str:
        e = list(self.edits)
        shown = e if len(e) <= 4 else e[:1] + [f"... {len(e) - 3} more ..."] + e[-2:]
        return "autosave: " + ("; ".join(shown) if len(e) == 1 else f"{len(e)} edits: " + "; ".join(shown))


def _person_file(annotator: str) -> str:
    # Readable, and exact: two names that slug alike ("Ana.Ruiz", "Ana Ruiz") still get their own file.
    key = person_key(annotator)
    return f"{annotator_slug(key)}-{hashlib.sha256(key.encode()).hexdigest()[:10]}.json"


def write_working_copy(ds: Dataset, wc: WorkingCopy) -> None:
    """Keep ``wc`` as its author's working copy of the dance (replacing the previous one)."""
    annotator = check_annotator(wc.annotator)
    body = {
        "choreography_id": wc.choreography_id,
        "annotator": annotator,
        "base_revision": int(wc.base_revision),
        "steps": [[s.cau, int(s.n_beats)] for s in wc.specs],
        "edits": list(wc.edits),
        "updated_at_s": float(wc.updated_at_s),
    }
    ds.write_working_copy(wc.choreography_id, _person_file(annotator), (json.dumps(body) + "\n").encode())


def read_working_copy(ds: Dataset, choreography_id: str, annotator: str) -> WorkingCopy | None:
    """``annotator``'s working copy of the dance, or None (another person's is never returned)."""
    if not (annotator or "").strip():
        return None
    raw = ds.read_working_copy(choreography_id, _person_file(annotator))
    if raw is None:
        return None
    try:
        b = json.loads(raw)
        wc = WorkingCopy(
            str(b["choreography_id"]),
            str(b["annotator"]),
            int(b["base_revision"]),
            tuple(StepSpec(str(c), int(n)) for c, n in b["steps"]),
            tuple(str(x) for x in b["edits"]),
            float(b["updated_at_s"]),
        )
    except (ValueError, KeyError, TypeError) as exc:
        raise DatasetError(
            f"{ds.root}: the working copy of {choreography_id} by {annotator} is not readable ({exc}); "
            "remove it from the working/ folder to start from the dance's revision"
        ) from None
    if wc.choreography_id != choreography_id or not same_person(wc.annotator, annotator):
        return None
    return wc


def discard_working_copy(ds: Dataset, choreography_id: str, annotator: str) -> bool:
    """Drop the person's working copy (its edits were saved another way, or the person chose the dataset's revision)."""
    if not (annotator or "").strip():
        return False
    return ds.remove_working_copy(choreography_id, _person_file(annotator))


def commit_working_copy(
    ds: Dataset,
    wc: WorkingCopy,
    grid_times_s: np.ndarray | None = None,
    offset_beat: int | None = None,
    actor: object = None,
) -> int:
    """End the burst: its steps become one draft revision, then the working copy goes. Returns the revision.

    Made on an older revision than the dance's newest: :class:`ConflictError`, and the
    working copy stays (nothing is lost; the app offers merge, mine or theirs).
    """
    rev = save_draft(
        ds,
        wc.choreography_id,
        wc.base_revision,
        wc.specs,
        wc.annotator,
        wc.comment(),
        grid_times_s,
        offset_beat,
        actor=actor,
    )
    discard_working_copy(ds, wc.choreography_id, wc.annotator)
    return rev


def submit(
    ds: Dataset,
    choreography_id: str,
    base_revision: int,
    specs: Specs,
    annotator: str,
    comment: str | None = None,
    grid_times_s: np.ndarray | None = None,
    offset_beat: int | None = None,
    actor: object = None,
) -> int:
    """Append the steps as a submitted revision, for a reviewer to approve or send back (``actor``: see
    :func:`new_dance`)."""
    if not specs:
        raise DatasetError(f"{choreography_id}: a dance with no steps cannot be submitted")
    return save_revision(
        ds,
        choreography_id,
        base_revision,
        specs,
        annotator,  # checked by authorize
        status="submitted",
        comment=comment or "submitted for review",
        end_s=end_time_s(grid_times_s, offset_beat, specs),
        actor=actor,
        action="submit",
    )


def review(
    ds: Dataset,
    choreography_id: str,
    base_revision: int,
    reviewer: str,
    approve: bool,
    comment: str | None = None,
    actor: object = None,
) -> int:
    """Approve the submitted revision, or send it back to draft with a comment saying what to change.

    With accounts, ``actor`` is a reviewer's or an admin's session, and nobody reviews a dance they authored or
    edited (:func:`choreo.dataset.choreography.content_authors`): :class:`PermissionDenied`."""
    reviewer = authorize(ds, actor, "review", reviewer).name
    t = ds.read_tables(["choreographies", "steps"])
    cur = current_row(t["choreographies"], choreography_id)
    if cur is None:
        raise DatasetError(f"{ds.root}: choreography '{choreography_id}' does not exist")
    if int(cur["revision"]) != base_revision:
        raise ConflictError(
            f"{choreography_id}: revision {int(cur['revision'])} was saved by {cur['annotator']} at "
            f"{cur['created_at']} "
            f"while you reviewed revision {base_revision}; look at it and review again"
        )
    if str(cur["status"]) != "submitted":
        raise DatasetError(
            f"{choreography_id}: revision {base_revision} is {cur['status']}, not submitted; only submitted dances "
            "are reviewed"
        )
    if same_person(str(cur["annotator"]), reviewer):
        raise PermissionDenied(f"{choreography_id}: {reviewer} submitted this revision; another person reviews it")
    if not approve and not (comment or "").strip():
        raise DatasetError(f"{choreography_id}: say what to change when sending a dance back")
    specs = specs_from_steps(steps_of(t["steps"], choreography_id, base_revision))
    text = (comment or "").strip()
    return save_revision(
        ds,
        choreography_id,
        base_revision,
        specs,
        reviewer,
        status="approved" if approve else "draft",
        comment=("approved" + (f": {text}" if text else "")) if approve else f"sent back: {text}",
        actor=actor,
        action="review",
    )
