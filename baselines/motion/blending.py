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


def junction_shifts(d: DanceMotion, mask_frames: int, margin_frames: int) -> list[int]:
    """Per junction of ``d``, the frames its span of ``mask_frames`` moves by to the chosen cut
    (:mod:`choreo.baselines.motion.cuts`): at most ``margin_frames``, the span still covering the junction and
    lying in the two steps that meet there; 0 everywhere when ``margin_frames`` is 0."""
    if margin_frames <= 0 or not d.junctions:
        return [0] * len(d.junctions)
    from choreo.baselines.motion.cuts import choose_shift, pose_features

    feats = pose_features(d.joint_centres_mm(), d.local_quat[:, 0])
    out = []
    for j in d.junctions:
        a0 = j - mask_frames // 2
        before, after = d.step_of_frame[j - 1], d.step_of_frame[j]
        ok = [
            s
            for s in range(-margin_frames, margin_frames + 1)
            if a0 + s < j < a0 + s + mask_frames
            and a0 + s - 2 >= 0
            and a0 + s + mask_frames + 1 < d.n_frames
            and d.step_of_frame[a0 + s - 1] == before
            and d.step_of_frame[a0 + s + mask_frames] == after
        ]
        out.append(choose_shift(feats, (a0, a0 + mask_frames), ok))
    return out


def apply_transitions(d: DanceMotion, model: Transition, cut_margin_frames: int = 0) -> DanceMotion:
    """The dance with each junction's ``mask_frames`` filled by ``model`` (at the dance's frame rate): centred on
    the junction, or moved by up to ``cut_margin_frames`` to the chosen cut (:func:`junction_shifts`)."""
    q, p = d.local_quat.copy(), d.root_position_mm.copy()
    T, m = model.context_frames, model.mask_frames
    for j, shift in zip(d.junctions, junction_shifts(d, m, cut_margin_frames)):
        wq, wp, first = window_around(q, p, j + shift, T)
        start = T // 2 - m // 2
        fq, fp = model.fill(wq, wp, start, start + m)
        for k in range(start, start + m):
            f = first + k
            if 0 <= f < d.n_frames:
                q[f], p[f] = fq[k], fp[k]
    return d.with_motion(q, p)


def blend_run_json(cfg: BlendConfig) -> str:
    return json.dumps(LinearBlend(cfg).to_json(), indent=1)
