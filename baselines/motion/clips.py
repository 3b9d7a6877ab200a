"""Each CAU's clip as skeleton motion, with the frames its musical beats fall on.

A clip's beats: a CAU clip starts on a beat and lasts ``n_beats`` beats, so its
musical beats are evenly spread over its frames unless its kinematic beats say
better. Beat ``i``'s anchor frame is the kinematic beat nearest the even
position ``i * n_frames / n_beats`` when one lies within ``tolerance_s`` of it
(a reliable beat), else the even position; anchors are kept strictly
increasing. Kinematic beats come from the dataset's ``kinematic_beats`` table
when ``choreo mocap beats`` stored them, else they are detected on the clip's
solved wrist and ankle centres with the same detector
(:func:`choreo.dataset.mocap.beats.detect`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from choreo.dataset.mocap import beats as kbeats
from choreo.dataset.mocap import skeleton as sk
from choreo.dataset.mocap.gaps import hold_nearest
from choreo.dataset.mocap.io import MocapError
from choreo.dataset.store import Dataset, DatasetError

BEAT_EFFECTORS = ("LWrist", "RWrist", "LAnkle", "RAnkle")  # joint centres standing in for the wrist and ankle markers


class MotionError(DatasetError):
    """A request the motion stage cannot serve (exit code 2); the message names what is missing."""


@dataclass(frozen=True)
class ClipMotion:
    """One clip's frames as skeleton motion at ``frame_rate_hz``."""

    clip_id: str
    cau: str
    local_quat: np.ndarray  # (n_frames, n_joints, 4) unit quaternions, no NaN
    root_position_mm: np.ndarray  # (n_frames, 3) [mm], no NaN
    frame_rate_hz: float
    beat_frames: np.ndarray  # (n_beats,) anchor frame of each musical beat, from the clip's first frame [frames]
    beat_source: str  # 'kinematic', 'even' or 'mixed'

    @property
    def n_frames(self) -> int:
        return int(self.local_quat.shape[0])


@dataclass(frozen=True)
class ClipLibrary:
    """The clip of each CAU that has one, the skeleton they share, and what could not be used."""

    clips: dict[str, ClipMotion]
    joints: tuple[str, ...]
    parents: tuple[int, ...]
    offsets_mm: np.ndarray  # (n_joints, 3) rest offsets of the first clip's subject [mm]
    frame_rate_hz: float
    problems: dict[str, str] = field(default_factory=dict)  # CAU -> why it has no usable clip


def beat_anchors(
    n_frames: int, n_beats: int, kinematic_frames: np.ndarray, frame_rate_hz: float, tolerance_s: float = 0.1
) -> tuple[np.ndarray, str]:
    """(n_beats,) anchor frames of a clip's musical beats and where they came from (see the module docstring)."""
    if n_beats < 1:
        raise ValueError(f"a clip lasts at least one beat, got {n_beats}")
    even = np.arange(n_beats) * (n_frames / n_beats)
    kf = np.asarray(kinematic_frames, dtype=np.float64)
    anchors = even.copy()
    used = np.zeros(n_beats, dtype=bool)
    if kf.size:
        near = kf[np.argmin(np.abs(even[:, None] - kf[None, :]), axis=1)]
        used = np.abs(near - even) <= tolerance_s * frame_rate_hz
        anchors[used] = near[used]
    # keep the anchors strictly increasing and inside the clip: a time warp must run forwards
    for i in range(1, n_beats):
        if anchors[i] <= anchors[i - 1] + 0.5:
            anchors[i], used[i] = even[i] if even[i] > anchors[i - 1] + 0.5 else anchors[i - 1] + 0.5, False
    anchors = np.clip(anchors, 0.0, max(n_frames - 1.0, 0.0))
    source = "kinematic" if used.all() else "even" if not used.any() else "mixed"
    return anchors, source


def clip_motion(
    clip_id: str,
    cau: str,
    motion: sk.SkeletonMotion,
    n_beats: int,
    kinematic_frames: np.ndarray | None = None,
    tolerance_s: float = 0.1,
) -> ClipMotion:
    """A clip's motion from its (already sliced) solved skeleton; gaps hold the nearest solved frame."""
    if motion.n_frames < 2:
        raise MotionError(f"clip {clip_id}: {motion.n_frames} frames, too few to move")
    J = len(motion.joints)
    q = np.empty_like(motion.local_quat)
    for j in range(J):
        qj = motion.local_quat[:, j]
        q[:, j] = hold_nearest(qj, np.isfinite(qj).all(axis=1), np.array([0.0, 0.0, 0.0, 1.0]))
    root = motion.root_position_mm
    root = hold_nearest(root, np.isfinite(root).all(axis=1), np.zeros(3))
    if kinematic_frames is None:
        idx = [motion.joints.index(e) for e in BEAT_EFFECTORS if e in motion.joints]
        try:
            kinematic_frames = kbeats.detect(motion.joint_centres_mm[:, idx], motion.frame_rate_hz).frames
        except ValueError:
            kinematic_frames = np.zeros(0)
    anchors, source = beat_anchors(motion.n_frames, n_beats, kinematic_frames, motion.frame_rate_hz, tolerance_s)
    return ClipMotion(clip_id, cau, q, root, motion.frame_rate_hz, anchors, source)


def load_clip_library(ds: Dataset, caus: list[str] | None = None) -> ClipLibrary:
    """The clips of ``caus`` (default: every CAU with a clip), one per CAU: its first clip by id whose file is stored.

    CAUs without a clip, clips whose skeleton cannot be solved and clips of
    another skeleton layout are listed in ``problems`` with why, not raised: the
    dance holds its pose there. Raises :class:`MotionError` when no clip at all is usable.
    """
    from choreo.dataset.mocap.clips import clip_for, clip_frame_indices
    from choreo.dataset.mocap.skeleton_store import load_skeleton

    t = ds.read_tables(["clips", "c3d_files", "kinematic_beats"])
    wanted = sorted(set(caus) if caus is not None else set(t["clips"]["cau"]))
    cache: dict[str, sk.SkeletonMotion | str] = {}
    clips: dict[str, ClipMotion] = {}
    problems: dict[str, str] = {}
    layout: tuple | None = None
    ref: sk.SkeletonMotion | None = None
    kb = t["kinematic_beats"]
    for cau in wanted:
        clip = clip_for(t["clips"], t["c3d_files"], cau)
        if clip is None:
            listed = t["clips"][t["clips"]["cau"] == cau]
            problems[cau] = (
                "no clip in the clips table"
                if listed.empty
                else f"its clips' C3D files are absent ({', '.join(sorted(set(listed['c3d_id'])))})"
            )
            continue
        c3d_id = str(clip["c3d_id"])
        if c3d_id not in cache:
            try:
                cache[c3d_id] = load_skeleton(ds, c3d_id)
            except MocapError as exc:
                cache[c3d_id] = f"skeleton of {c3d_id} could not be solved ({exc})"
        m = cache[c3d_id]
        if isinstance(m, str):
            problems[cau] = m
            continue
        if layout is None:
            layout, ref = (m.joints, m.parents), m
        elif (m.joints, m.parents) != layout:
            problems[cau] = f"clip {clip['clip_id']}'s skeleton has another joint layout than {ref.joints[:3]}..."
            continue
        a, b = clip_frame_indices(float(clip["start_frame"]), float(clip["end_frame"]), m.n_frames)
        nb = 1 if pd.isna(clip["n_beats"]) else int(clip["n_beats"])
        mine = kb[kb["clip_id"] == clip["clip_id"]]
        kin = None if mine.empty else mine["frame"].to_numpy(dtype=np.float64) - a
        try:
            clips[cau] = clip_motion(str(clip["clip_id"]), cau, m.slice(a, b), nb, kin)
        except MotionError as exc:
            problems[cau] = str(exc)
    if ref is None or not clips:
        why = "; ".join(f"{c}: {p}" for c, p in list(problems.items())[:5])
        raise MotionError(f"{ds.root}: no CAU has a usable clip" + (f" ({why})" if why else ""))
    return ClipLibrary(clips, ref.joints, ref.parents, np.nan_to_num(ref.offsets_mm), ref.frame_rate_hz, problems)
