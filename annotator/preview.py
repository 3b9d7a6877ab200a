"""The annotator's dance preview: which clip each step shows, as drawable joint centres.

Each step of a dance becomes a :class:`choreo.dataset.mocap.assemble.Segment` of its
CAU's clip (:func:`choreo.dataset.mocap.clips.clip_for`); a step whose CAU has no clip
or whose skeleton cannot be solved holds the previous pose, and the page says
which steps were held.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from choreo.dataset.choreography import StepSpec
from choreo.dataset.mocap import skeleton as sk
from choreo.dataset.mocap.assemble import PREVIEW_FPS, Segment
from choreo.dataset.mocap.clips import clip_for, clip_frame_indices
from choreo.dataset.mocap.io import MocapError
from choreo.dataset.mocap.skeleton_store import load_skeleton
from choreo.dataset.store import Dataset


def clip_joints(
    ds: Dataset, clip: pd.Series, cache: dict | None = None
) -> tuple[np.ndarray, tuple[str, ...], list[tuple[int, int]], float]:
    """(n, J, 3) joint centres of a clip's frames [mm], the joint names, bones and frame rate, via the mocap library."""
    cache = {} if cache is None else cache
    c3d_id = str(clip["c3d_id"])
    if c3d_id not in cache:
        cache[c3d_id] = load_skeleton(ds, c3d_id)
    m = cache[c3d_id]
    a, b = clip_frame_indices(float(clip["start_frame"]), float(clip["end_frame"]), m.n_frames)
    return m.joint_centres_mm[a:b], m.joints, sk.bones(m), float(m.frame_rate_hz)


def dance_segments(
    ds: Dataset, specs: Sequence[StepSpec], beat_times_s: np.ndarray, tables: dict[str, pd.DataFrame]
) -> tuple[list[Segment], tuple[str, ...], list[tuple[int, int]]]:
    """Each step's segment for :func:`choreo.dataset.mocap.assemble.assemble`.

    ``beat_times_s`` (budget + 1,) are the dance's beat times [s].
    """
    cache: dict = {}
    segs: list[Segment] = []
    joints: tuple[str, ...] = ()
    bones: list[tuple[int, int]] = []
    beat = 0
    for s in specs:
        dur = float(beat_times_s[beat + s.n_beats] - beat_times_s[beat])
        beat += s.n_beats
        clip = clip_for(tables["clips"], tables["c3d_files"], s.cau)
        pts = None
        fps = PREVIEW_FPS
        if clip is not None:
            try:
                pts, joints, bones, fps = clip_joints(ds, clip, cache)
            except MocapError:
                pts = None  # unsolvable file: the preview holds the pose and the warnings say why
        segs.append(Segment(pts, fps, dur, s.cau))
    return segs, joints, bones
