"""The transition methods the real-junction study compares, by name, each a
:class:`~choreo.baselines.motion.blending.Transition` (``fill(quat, root_mm, start, end)`` on one window).

``zero-velocity``  every filled frame holds the last known frame (LaFAN1's zero-velocity baseline).
``slerp``          slerp of the joint rotations and lerp of the root between the known frames either side
                   (LaFAN1's interpolation baseline; this is what the toolkit called linear blending,
                   :class:`~choreo.baselines.motion.blending.LinearBlend`).
``blend``          a cross-fade of the two clips' motion, as when overlapping clips are blended: each clip is
                   continued into the span by its own frames reflected through its known end frame (the clip
                   before played on, the clip after played early: pose and velocity carry on), and filled
                   frame ``k`` of ``n`` slerps the one towards the other at weight ``(k + 1) / (n + 1)``
                   (the root likewise, by lerp).
``cubic``          the cubic Hermite fill the model starts from
                   (:func:`~choreo.baselines.motion.inpainting.cubic_fill`).
``inpainting``     a trained run (:class:`~choreo.baselines.motion.train.InpaintTransition`).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from choreo.baselines.motion.blending import BlendConfig, LinearBlend, Transition
from choreo.baselines.motion.rotations import slerp

METHODS = ("zero-velocity", "slerp", "blend", "cubic", "inpainting")


def _check_span(quat: np.ndarray, start: int, end: int, before: int = 1, after: int = 1) -> None:
    T = quat.shape[0]
    if not (before <= start < end <= T - after):
        raise ValueError(
            f"a span [{start}, {end}) of {T} frames needs {before} known frame(s) before it and {after} after it"
        )


class ZeroVelocity:
    """Hold the last known pose and root position over the span."""

    kind = "zero-velocity"

    def __init__(self, mask_frames: int = 64):
        self.mask_frames, self.context_frames = mask_frames, mask_frames + 2

    def fill(self, quat: np.ndarray, root_mm: np.ndarray, start: int, end: int) -> tuple[np.ndarray, np.ndarray]:
        _check_span(quat, start, end)
        q, p = quat.copy(), root_mm.copy()
        q[start:end], p[start:end] = quat[start - 1], root_mm[start - 1]
        return q, p


class CrossFade:
    """The two clips' motion cross-faded over the span (see the module docstring); it reads ``n`` known frames
    either side of an ``n``-frame span, fewer where the window ends (the edge frame is repeated)."""

    kind = "blend"

    def __init__(self, mask_frames: int = 64):
        self.mask_frames, self.context_frames = mask_frames, 3 * mask_frames

    def fill(self, quat: np.ndarray, root_mm: np.ndarray, start: int, end: int) -> tuple[np.ndarray, np.ndarray]:
        _check_span(quat, start, end)
        T, n = quat.shape[0], end - start
        t = np.arange(1, n + 1)  # filled frame k = start + t - 1
        qa, qb = Rotation.from_quat(quat[start - 1]), Rotation.from_quat(quat[end])  # (J,) the known frames
        # the clip before played on: its frame start - 1 + t is the point reflection of frame start - 1 - t through
        # frame start - 1 (pose and velocity continue); the clip after played early, reflected through frame end
        out_q = np.empty((n, quat.shape[1], 4))
        out_p = np.empty((n, 3))
        for i, ti in enumerate(t):
            ia, ib = max(start - 1 - ti, 0), min(end + (n + 1 - ti), T - 1)
            cont = (qa * Rotation.from_quat(quat[ia]).inv() * qa).as_quat()
            early = (qb * Rotation.from_quat(quat[ib]).inv() * qb).as_quat()
            w = ti / (n + 1.0)
            out_q[i] = slerp(cont, early, w)
            out_p[i] = (1 - w) * (2 * root_mm[start - 1] - root_mm[ia]) + w * (2 * root_mm[end] - root_mm[ib])
        q, p = quat.copy(), root_mm.copy()
        q[start:end], p[start:end] = out_q, out_p
        return q, p


def baseline(name: str, mask_frames: int, parents: tuple[int, ...] | None = None, cfg=None) -> Transition:
    """The baseline ``name`` of :data:`METHODS` (all but ``inpainting``); ``cubic`` needs the skeleton's
    ``parents`` (and takes the fill settings of ``cfg``, an InpaintConfig, default the toolkit's)."""
    if name == "zero-velocity":
        return ZeroVelocity(mask_frames)
    if name == "slerp":
        return LinearBlend(BlendConfig(mask_frames))
    if name == "blend":
        return CrossFade(mask_frames)
    if name == "cubic":
        from dataclasses import replace

        from choreo.baselines.motion.inpainting import InpaintConfig
        from choreo.baselines.motion.train import InpaintTransition

        if parents is None:
            raise ValueError("the cubic fill works on the model's parameters: give the skeleton's parents")
        return InpaintTransition(None, replace(cfg or InpaintConfig(), masked_input="cubic"), parents, mask_frames)
    raise ValueError(f"no baseline {name!r}; the baselines are {METHODS[:-1]}")
