"""Transitions at the junctions of a dance, and the linear-blending baseline.

A transition model fills a masked span of frames from the frames around it:
:meth:`fill` takes a window ``(T, J, 4)`` of rotations and ``(T, 3)`` of root
positions with frames ``[start, end)`` masked and returns the window with them
filled. :func:`apply_transitions` cuts such a window around each junction of a
dance (``context_frames`` long, the middle ``mask_frames`` masked, edges padded
by repeating the first and last frames) and pastes the filled frames back.

Linear blending (the paper's baseline): the masked frames go from the last
frame before the mask to the first frame after it, rotations by slerp, the root
by lerp, at weights ``(k + 1) / (m + 1)`` for the ``m`` masked frames.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Protocol

import numpy as np

from choreo.baselines.motion.clips import MotionError
from choreo.baselines.motion.rotations import slerp
from choreo.baselines.motion.sequence import DanceMotion

BLEND_WINDOWS = (16, 32, 64, 128)  # the window study of the paper's Table 3 [frames]


class Transition(Protocol):
    context_frames: int
    mask_frames: int

    def fill(self, quat: np.ndarray, root_mm: np.ndarray, start: int, end: int) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class BlendConfig:
    mask_frames: int = 64  # frames replaced at each junction, centred on it [frames]

    def __post_init__(self) -> None:
        if self.mask_frames < 1:
            raise MotionError(f"a blending window lasts at least 1 frame, got {self.mask_frames}")


class LinearBlend:
    """Slerp the joints and lerp the root across the masked frames (see the module docstring)."""

    kind = "blend"

    def __init__(self, cfg: BlendConfig = BlendConfig()):
        self.cfg = cfg
        self.mask_frames = cfg.mask_frames
        self.context_frames = cfg.mask_frames + 2  # one known frame each side is all it reads

    def fill(self, quat: np.ndarray, root_mm: np.ndarray, start: int, end: int) -> tuple[np.ndarray, np.ndarray]:
        T = quat.shape[0]
        if not 0 < start < end < T:
            raise ValueError(f"a blended span needs a known frame on each side: [{start}, {end}) in {T} frames")
        m = end - start
        w = (np.arange(m) + 1.0) / (m + 1.0)
        q, p = quat.copy(), root_mm.copy()
        q[start:end] = slerp(quat[start - 1][None], quat[end][None], w[:, None])
        p[start:end] = root_mm[start - 1] + w[:, None] * (root_mm[end] - root_mm[start - 1])
        return q, p

    def to_json(self) -> dict:
        return {"kind": self.kind, "config": asdict(self.cfg)}


def window_around(
    quat: np.ndarray, root_mm: np.ndarray, centre: int, length: int
) -> tuple[np.ndarray, np.ndarray, int]:
    """``length`` frames starting at ``centre - length // 2`` (edge frames repeated past the ends), and that first
    frame."""
    first = centre - length // 2
    idx = np.clip(np.arange(first, first + length), 0, quat.shape[0] - 1)
    return quat[idx], root_mm[idx], first


def apply_transitions(d: DanceMotion, model: Transition) -> DanceMotion:
    """The dance with each junction's middle ``mask_frames`` filled by ``model`` (at the dance's frame rate)."""
    q, p = d.local_quat.copy(), d.root_position_mm.copy()
    T, m = model.context_frames, model.mask_frames
    for j in d.junctions:
        wq, wp, first = window_around(q, p, j, T)
        start = T // 2 - m // 2
        fq, fp = model.fill(wq, wp, start, start + m)
        for k in range(start, start + m):
            f = first + k
            if 0 <= f < d.n_frames:
                q[f], p[f] = fq[k], fp[k]
    return d.with_motion(q, p)


def blend_run_json(cfg: BlendConfig) -> str:
    return json.dumps(LinearBlend(cfg).to_json(), indent=1)
