"""The assembled dance as motion: each step's clip fitted to its beats, joined end to end, blended at the junctions.

Until a learned transition model exists, junctions are joined the simple way:
each clip is time-warped linearly to last exactly its step on the music's grid,
moved on the floor so that its root (joint 0, the hips) starts where the
previous clip's ended, and the first ``blend_s`` seconds of each clip are
blended linearly from the previous clip's last pose. Steps without motion
(NIL waits, HOLD, a CAU without a clip) hold the previous pose.

Shapes: points are (n_frames, n_points, 3) in the lab frame [mm], z up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd

PREVIEW_FPS = 25.0  # animation frames per second of the preview [fps]
BLEND_S = 0.2  # linear blend after each junction [s]


@dataclass(frozen=True)
class Segment:
    """One step's motion: ``points`` (n, P, 3) at ``frame_rate_hz``, or None to hold the previous pose."""

    points: np.ndarray | None
    frame_rate_hz: float
    duration_s: float  # how long the step lasts in the music [s]
    label: str


@dataclass(frozen=True)
class Assembled:
    points: np.ndarray  # (n, P, 3) [mm]
    frame_rate_hz: float
    step_of_frame: np.ndarray  # (n,) step position shown at each frame
    labels: tuple[str, ...]  # per step


def _fill_nan(p: np.ndarray) -> np.ndarray:
    """Carry each point's last seen position over frames where it is missing (then back-fill the start)."""
    out = p.copy()
    for j in range(out.shape[1]):
        for ax in range(3):
            s = pd.Series(out[:, j, ax])
            out[:, j, ax] = s.ffill().bfill().fillna(0.0).to_numpy()
    return out


def _warp(p: np.ndarray, n_out: int) -> np.ndarray:
    """Resample (n, P, 3) to n_out frames by linear interpolation over normalised time."""
    if p.shape[0] == 1 or n_out == 1:
        return np.repeat(p[:1], n_out, axis=0)
    src = np.linspace(0.0, 1.0, p.shape[0])
    dst = np.linspace(0.0, 1.0, n_out)
    flat = p.reshape(p.shape[0], -1)
    return np.stack([np.interp(dst, src, flat[:, k]) for k in range(flat.shape[1])], axis=1).reshape(
        n_out, *p.shape[1:]
    )


def assemble(segments: Sequence[Segment], fps: float = PREVIEW_FPS, blend_s: float = BLEND_S) -> Assembled:
    """Join the steps' motions into one animation at ``fps``."""
    if not fps > 0:
        raise ValueError(f"preview frame rate must be positive, got {fps}")
    shapes = {s.points.shape[1:] for s in segments if s.points is not None}
    if len(shapes) > 1:
        raise ValueError(f"clips have different point sets {sorted(shapes)}; a preview joins clips of one skeleton")
    if not shapes:
        raise ValueError("no step of this dance has motion to show")
    shape = shapes.pop()
    first = next(s.points for s in segments if s.points is not None)
    last_pose = _fill_nan(first[:1])[0]
    k_blend = max(0, int(round(blend_s * fps)))
    parts: list[np.ndarray] = []
    owner: list[np.ndarray] = []
    for i, s in enumerate(segments):
        n = max(1, int(round(s.duration_s * fps)))
        if s.points is None or s.points.shape[0] == 0:
            seg = np.repeat(last_pose[None], n, axis=0)
        else:
            seg = _warp(_fill_nan(np.asarray(s.points, dtype=float)), n)
            shift = np.zeros(3)
            shift[:2] = last_pose[0, :2] - seg[0, 0, :2]  # continue on the floor from where the previous step ended
            seg = seg + shift
            m = min(k_blend, n)
            if parts and m:
                w = (np.arange(1, m + 1) / (m + 1))[:, None, None]
                seg[:m] = (1 - w) * last_pose[None] + w * seg[:m]
        parts.append(seg)
        owner.append(np.full(n, i))
        last_pose = seg[-1]
    pts = np.concatenate(parts) if parts else np.zeros((0, *shape))
    return Assembled(pts, fps, np.concatenate(owner), tuple(s.label for s in segments))
