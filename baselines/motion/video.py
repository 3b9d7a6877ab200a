"""A dance as a stick-figure video: frames drawn in memory, on the music's clock (pure: arrays in, frames out).

The view is the lab frame from the front: lab x to the right, lab z (up) upward,
scaled once so that every frame of the dance fits with a margin, so the
dancer's travel across the floor shows. Frame ``k`` of the video sits at
``k / fps`` seconds of the music: before the dance starts the first pose is
held, so the music (muxed from its start, see :func:`choreo.baselines.motion.io.write_video`)
and the figure stay in step. Each frame names the step it shows.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from choreo.baselines.motion.sequence import DanceMotion


@dataclass(frozen=True)
class VideoConfig:
    width_px: int = 640
    height_px: int = 480
    margin: float = 0.08  # share of the frame left free on each side
    line_px: int = 4
    background: tuple[int, int, int] = (250, 250, 250)
    bone_colour: tuple[int, int, int] = (30, 60, 160)
    joint_colour: tuple[int, int, int] = (200, 40, 40)


def video_frame_count(d: DanceMotion) -> int:
    """Frames of the video: the music from 0 s to the dance's last frame, at the dance's rate."""
    return int(round(d.start_s * d.fps)) + d.n_frames


def _projection(centres_mm: np.ndarray, cfg: VideoConfig) -> tuple[float, float, float]:
    """(scale [px/mm], x offset [mm], z offset [mm]) mapping the lab's x-z plane of every frame into the picture."""
    xz = centres_mm[..., [0, 2]].reshape(-1, 2)
    xz = xz[np.isfinite(xz).all(axis=1)]
    if xz.size == 0:
        return 1.0, 0.0, 0.0
    lo, hi = xz.min(axis=0), xz.max(axis=0)
    span = np.maximum(hi - lo, 1.0)
    usable = np.array([cfg.width_px, cfg.height_px]) * (1 - 2 * cfg.margin)
    scale = float(np.min(usable / span))
    centre = (lo + hi) / 2
    return scale, float(centre[0]), float(centre[1])


def render_frames(d: DanceMotion, steps: list[str], cfg: VideoConfig = VideoConfig()) -> Iterator[np.ndarray]:
    """Yield the video's frames, each ``(height_px, width_px, 3)`` uint8 RGB (see the module docstring)."""
    from PIL import Image, ImageDraw

    centres = d.joint_centres_mm()  # (n_frames, n_joints, 3) [mm]
    scale, cx, cz = _projection(centres, cfg)
    w, h = cfg.width_px, cfg.height_px
    px = np.empty(centres.shape[:2] + (2,))
    px[..., 0] = w / 2 + (centres[..., 0] - cx) * scale
    px[..., 1] = h / 2 - (centres[..., 2] - cz) * scale  # image rows grow downward, lab z upward
    bones = [(j, p) for j, p in enumerate(d.parents) if p >= 0]
    lead = int(round(d.start_s * d.fps))
    r = cfg.line_px
    for k in range(video_frame_count(d)):
        f = min(max(k - lead, 0), d.n_frames - 1)
        img = Image.new("RGB", (w, h), cfg.background)
        draw = ImageDraw.Draw(img)
        p = px[f]
        for j, q in bones:
            if np.isfinite(p[j]).all() and np.isfinite(p[q]).all():
                draw.line([tuple(p[q]), tuple(p[j])], fill=cfg.bone_colour, width=cfg.line_px)
        for x, y in p[np.isfinite(p).all(axis=1)]:
            draw.ellipse([x - r, y - r, x + r, y + r], fill=cfg.joint_colour)
        s = int(d.step_of_frame[f])
        label = "before the dance" if k < lead else f"step {s + 1}: {steps[s] if s < len(steps) else ''}"
        draw.text((10, 10), f"{k / d.fps:6.2f} s  {label}", fill=(0, 0, 0))
        yield np.asarray(img)
