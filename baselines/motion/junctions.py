"""Real junctions: consecutive CAU clips cut from one recording, whose true transition the recording holds.

In the release, a recording of a whole choreography is cut into CAU clips end
to end (``movement_interval.csv``: a clip ends at frame 1204 and the next one
starts at 1205.2). Where two clips of one take follow each other within
``max_gap_frames``, the dancer moved from one figure to the next while the
cameras ran: the frames around the boundary are the transition a synthesized
dance has to make up, and they are known.

Conventions. Frames are stored frame indices of the recording (80 fps in the
release). A clip spans the frames ``k`` with ``start_frame <= k < end_frame``
(:func:`choreo.dataset.mocap.clips.clip_frame_indices`). A junction's
``boundary_frame`` is the first frame of the clip after it, rounded half-way
through the gap: ``round((end_before + start_after) / 2)``. The span of a
transition of ``n`` frames is ``[boundary - n // 2, boundary - n // 2 + n)``
(half-open), its ``margin``: how far it can move and still lie inside the two
clips (:func:`span_fits`).

Held out by recording: a test set is the junctions of recordings no model
trained on (:func:`junction_heldout`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from choreo.baselines.motion.clips import MotionError

MAX_GAP_FRAMES = 8.0  # consecutive clips further apart than this are not one movement [frames] (0.1 s at 80 fps)
TRANSITION_FRAMES = (16, 32, 64)  # the fixed lengths scored, as in-betweening benchmarks do (LaFAN1) [frames]


@dataclass(frozen=True, kw_only=True)
class Junction:
    """Two consecutive clips of one recording and the frame where one gives way to the other."""

    c3d_id: str
    before_clip_id: str
    after_clip_id: str
    before_cau: str
    after_cau: str
    before_start_frame: int  # the first frame of the clip before [frames]
    boundary_frame: int  # the first frame of the clip after (half-way through the gap) [frames]
    after_end_frame: int  # one past the last frame of the clip after [frames]
    gap_frames: float  # start of the clip after minus end of the one before, as the table has them [frames]

    def span(self, n_frames: int, shift: int = 0) -> tuple[int, int]:
        """[first, end) frames of a transition of ``n_frames`` across the boundary, moved by ``shift`` frames."""
        a = self.boundary_frame - n_frames // 2 + shift
        return a, a + n_frames

    def span_fits(self, n_frames: int, shift: int = 0) -> bool:
        """Whether that span, and the known frame either side of it, lie inside the two clips and the span still
        holds frames of both (it covers the cut)."""
        a, b = self.span(n_frames, shift)
        return self.before_start_frame < a < self.boundary_frame < b < self.after_end_frame


def junctions_from_clips(clips: pd.DataFrame, max_gap_frames: float = MAX_GAP_FRAMES) -> list[Junction]:
    """The real junctions of a clips table (columns ``clip_id``, ``cau``, ``c3d_id``, ``start_frame``,
    ``end_frame``), ordered by recording and frame.

    Clips are sorted by start frame within each recording; each one and the next
    form a junction when the next starts at most ``max_gap_frames`` after it ends
    (or overlaps it by no more than that). Raises ValueError naming a missing column.
    """
    need = ("clip_id", "cau", "c3d_id", "start_frame", "end_frame")
    missing = [c for c in need if c not in clips.columns]
    if missing:
        raise ValueError(f"a clips table needs the columns {need}; missing {missing}")
    if not max_gap_frames >= 0:
        raise ValueError(f"max_gap_frames must be >= 0, got {max_gap_frames}")
    out: list[Junction] = []
    for cid, g in clips.sort_values(["c3d_id", "start_frame", "end_frame"]).groupby("c3d_id", sort=True):
        rows = list(g.itertuples(index=False))
        for a, b in zip(rows[:-1], rows[1:]):
            gap = float(b.start_frame) - float(a.end_frame)
            if abs(gap) > max_gap_frames:
                continue
            out.append(
                Junction(
                    c3d_id=str(cid),
                    before_clip_id=str(a.clip_id),
                    after_clip_id=str(b.clip_id),
                    before_cau=str(a.cau),
                    after_cau=str(b.cau),
                    before_start_frame=int(math.ceil(float(a.start_frame))),
                    boundary_frame=int(np.floor((float(a.end_frame) + float(b.start_frame)) / 2 + 0.5)),
                    after_end_frame=int(math.ceil(float(b.end_frame))),
                    gap_frames=gap,
                )
            )
    return out


def junction_heldout(
    ids: list[str], junctions: list[Junction], n_test: int, seed: int, dance_type_of: dict[str, str] | None = None
) -> tuple[list[str], list[str]]:
    """(train, test) recordings: ``n_test`` drawn by the seed among the recordings that hold junctions, each of
    another dance type while types last (``dance_type_of``: recording -> type, e.g. its clips' CAU prefix).

    Raises MotionError when fewer than ``n_test`` of ``ids`` hold a junction or none would be left to train on.
    """
    have = sorted({j.c3d_id for j in junctions} & set(ids))
    if n_test > len(have) or n_test >= len(ids):
        raise MotionError(
            f"{len(have)} of {len(ids)} recordings hold real junctions; {n_test} cannot be held out and leave "
            "some to train on"
        )
    rng = np.random.default_rng(seed)
    order = [have[i] for i in rng.permutation(len(have))]
    types = dance_type_of or {}
    test: list[str] = []
    for cid in order:  # first one per dance type, then any
        if len(test) < n_test and types.get(cid) not in {types.get(t) for t in test}:
            test.append(cid)
    for cid in order:
        if len(test) < n_test and cid not in test:
            test.append(cid)
    test = sorted(test)
    return [i for i in sorted(ids) if i not in test], test


def dance_types(clips: pd.DataFrame) -> dict[str, str]:
    """Recording -> the dance type most of its clips are of (the CAU name's first letter)."""
    t = clips.assign(kind=clips["cau"].astype(str).str[0])
    return {str(k): str(g["kind"].mode().iloc[0]) for k, g in t.groupby("c3d_id")}
