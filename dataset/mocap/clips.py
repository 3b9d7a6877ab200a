"""CAU clips of a dataset: define, edit and delete them, their stored frames, what a clip or file name targets.

A clip is a frame range of a stored C3D file (fractional frames kept as given);
changing its range or beats drops its kinematic beats, which were detected on
the old range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

from choreo.dataset.accounts import require
from choreo.dataset.mocap.ingest import file_row
from choreo.dataset.mocap.io import MocapError
from choreo.dataset.records import Clip
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import ConflictError, Dataset


def _check_range(ds: Dataset, c3d_id: str, start: float, end: float, files: pd.DataFrame) -> float:
    r = file_row(ds, c3d_id, files)
    n = int(r["n_frames"])
    for name, v in (("start_frame", start), ("end_frame", end)):
        if not math.isfinite(v):
            raise MocapError(f"clip {name} must be a finite frame number, got {v}")
    if not (0 <= start < end <= n):
        raise MocapError(
            f"clip range [{start:g}, {end:g}) is not inside {c3d_id}'s {n} frames [0, {n}) or is empty; frames count "
            "from the first stored frame"
        )
    return float(r["frame_rate_hz"])


def add_clip(
    ds: Dataset,
    clip_id: str,
    cau: str,
    c3d_id: str,
    start_frame: float,
    end_frame: float,
    n_beats: int | None,
    *,
    actor: object = None,
) -> Clip:
    """Define a clip; frames are kept exactly as given (fractional allowed).
    ``actor``: with accounts, an admin's session (:func:`choreo.dataset.accounts.require`; None is not
    checked).
    """
    require(ds, actor, "manage_library")
    with ds.transaction(f"mocap clip add {clip_id}") as txn:
        t = {k: txn.read(k) for k in ("clips", "caus", "c3d_files")}
        if clip_id in set(t["clips"]["clip_id"]):
            raise MocapError(f"{ds.root}: clip {clip_id!r} exists; use 'choreo mocap clip edit' to change it")
        if cau not in set(t["caus"]["cau"]):
            raise MocapError(f"{ds.root}: CAU {cau!r} is not in the library (caus table)")
        if n_beats is not None and n_beats < 1:
            raise MocapError(f"clip {clip_id}: n_beats must be at least 1, got {n_beats}")
        fps = _check_range(ds, c3d_id, start_frame, end_frame, t["c3d_files"])
        clip = Clip(
            clip_id=clip_id,
            cau=cau,
            c3d_id=c3d_id,
            start_frame=float(start_frame),
            end_frame=float(end_frame),
            frame_rate_hz=fps,
            n_beats=n_beats,
            release_row=None,
            release_half_start_frame=None,
            release_half_end_frame=None,
        )
        txn.write("clips", pd.concat([t["clips"], frame_from_records("clips", [clip])]))
    return clip


def _drop_kinematics(txn, clip_ids: set[str]) -> None:
    for table in ("kinematic_beats", "clip_kinematics"):
        df = txn.read(table)
        if df["clip_id"].isin(clip_ids).any():
            txn.write(table, df[~df["clip_id"].isin(clip_ids)])


@dataclass(frozen=True)
class ClipValues:
    """What an editor sets of a clip: what a form shows, and what an edit checks is still there."""

    cau: str
    start_frame: float
    end_frame: float
    n_beats: int | None

    @classmethod
    def of(cls, row) -> ClipValues:
        """From a clips table row."""
        nb = None if pd.isna(row["n_beats"]) else int(row["n_beats"])
        return cls(str(row["cau"]), float(row["start_frame"]), float(row["end_frame"]), nb)

    def __str__(self) -> str:
        beats = "no beats" if self.n_beats is None else f"{self.n_beats} beats"
        return f"{self.cau}, frames {self.start_frame:g}-{self.end_frame:g}, {beats}"


def edit_clip(
    ds: Dataset,
    clip_id: str,
    *,
    cau: str | None = None,
    start_frame: float | None = None,
    end_frame: float | None = None,
    n_beats: int | None = None,
    expected: ClipValues | None = None,
    actor: object = None,
) -> Clip:
    """Change a clip's CAU, range or beats; its kinematic beats are dropped when the range or the beats change.

    ``expected``: the clip as the editor last saw it; if it has changed since (another editor saved it), nothing is
    written and ConflictError says what it is now.
    ``actor``: with accounts, an admin's session (:func:`choreo.dataset.accounts.require`; None is not
    checked).
    """
    require(ds, actor, "manage_library")
    with ds.transaction(f"mocap clip edit {clip_id}") as txn:
        t = {k: txn.read(k) for k in ("clips", "caus", "c3d_files")}
        cl = t["clips"]
        hit = cl["clip_id"] == clip_id
        if not hit.any():
            raise MocapError(f"{ds.root}: no clip {clip_id!r}")
        r = cl[hit].iloc[0]
        now = ClipValues.of(r)
        if expected is not None and now != expected:
            raise ConflictError(
                f"clip {clip_id} was changed by someone else since you opened it: it is now {now}, not {expected}; "
                "nothing was written"
            )
        new_cau = cau if cau is not None else str(r["cau"])
        if new_cau not in set(t["caus"]["cau"]):
            raise MocapError(f"{ds.root}: CAU {new_cau!r} is not in the library (caus table)")
        s = float(r["start_frame"]) if start_frame is None else float(start_frame)
        e = float(r["end_frame"]) if end_frame is None else float(end_frame)
        if n_beats is not None and n_beats < 1:
            raise MocapError(f"clip {clip_id}: n_beats must be at least 1, got {n_beats}")
        fps = _check_range(ds, str(r["c3d_id"]), s, e, t["c3d_files"])
        nb = n_beats if n_beats is not None else (None if pd.isna(r["n_beats"]) else int(r["n_beats"]))
        kept = {
            c: None if pd.isna(r[c]) else r[c]
            for c in ("release_row", "release_half_start_frame", "release_half_end_frame")
        }
        clip = Clip(
            clip_id=clip_id,
            cau=new_cau,
            c3d_id=str(r["c3d_id"]),
            start_frame=s,
            end_frame=e,
            frame_rate_hz=fps,
            n_beats=nb,
            **kept,
        )
        txn.write("clips", pd.concat([cl[~hit], frame_from_records("clips", [clip])]))
        if (s, e) != (now.start_frame, now.end_frame) or nb != now.n_beats:
            _drop_kinematics(txn, {clip_id})
    return clip


def delete_clip(ds: Dataset, clip_id: str, *, actor: object = None) -> None:
    """Remove a clip and its kinematic beats.
    ``actor``: with accounts, an admin's session (:func:`choreo.dataset.accounts.require`; None is not
    checked).
    """
    require(ds, actor, "manage_library")
    with ds.transaction(f"mocap clip delete {clip_id}") as txn:
        cl = txn.read("clips")
        if not (cl["clip_id"] == clip_id).any():
            raise MocapError(f"{ds.root}: no clip {clip_id!r}")
        txn.write("clips", cl[cl["clip_id"] != clip_id])
        _drop_kinematics(txn, {clip_id})


def clip_frame_indices(start_frame: float, end_frame: float, n_frames: int) -> tuple[int, int]:
    """Stored frames ``k`` with start <= k < end, as a slice [a, b) clipped to the file."""
    a = max(0, int(math.ceil(start_frame)))
    b = min(n_frames, int(math.ceil(end_frame)))
    return a, max(a, b)


@dataclass(frozen=True)
class Target:
    name: str
    c3d_id: str
    start: int  # first stored frame (inclusive)
    end: int  # exclusive
    clip: pd.Series | None


def resolve_target(ds: Dataset, name: str) -> Target:
    """A clip id (its frames) or a C3D id (all its frames)."""
    t = ds.read_tables(["clips", "c3d_files"])
    cl = t["clips"][t["clips"]["clip_id"] == name]
    if not cl.empty:
        c = cl.iloc[0]
        fr = file_row(ds, str(c["c3d_id"]), t["c3d_files"])
        a, b = clip_frame_indices(float(c["start_frame"]), float(c["end_frame"]), int(fr["n_frames"]))
        if b <= a:
            raise MocapError(
                f"clip {name}: range [{c['start_frame']:g}, {c['end_frame']:g}) holds no stored frame of "
                f"{c['c3d_id']} ({int(fr['n_frames'])} frames)"
            )
        return Target(name, str(c["c3d_id"]), a, b, c)
    if name in set(t["c3d_files"]["c3d_id"]):
        fr = file_row(ds, name, t["c3d_files"])
        return Target(name, name, 0, int(fr["n_frames"]), None)
    raise MocapError(f"{ds.root}: {name!r} is neither a clip nor a C3D file of the dataset")


def clip_for(clips: pd.DataFrame, c3d_files: pd.DataFrame, cau: str) -> pd.Series | None:
    """The clip shown for a CAU: its first clip (by id) whose C3D file is stored."""
    stored = set(c3d_files.loc[c3d_files["sha256"].notna(), "c3d_id"])
    mine = clips[(clips["cau"] == cau) & clips["c3d_id"].isin(stored)].sort_values("clip_id")
    return None if mine.empty else mine.iloc[0]
