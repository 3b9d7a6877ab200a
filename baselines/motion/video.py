"""A dance as a stick-figure video: frames drawn in memory, on the music's clock (pure: arrays in, frames out).

The camera (:class:`Camera`) is orthographic, looking at the dancer from ``azimuth_deg`` off the
front (lab -y) and ``elevation_deg`` above the floor, so that a figure turned side-on still shows
both arms and legs. It follows the dancer: its centre is the root's position on the floor,
smoothed over ``follow_s`` seconds, and a floor grid (lab z = 0, lines every ``grid_mm``) moves
under the figure, so travel across the floor shows as the floor passing by. Its scale is fitted
once so that every pose of every dance it was made for (:func:`camera_for`) fits the frame with
a margin: the dances of one song, rendered with one camera, show their dancers at one size.

Frame ``k`` of the video sits at ``k / fps`` seconds of the music: before the dance starts the
first pose is held, so the music (muxed from its start, see
:func:`choreo.baselines.motion.io.write_video`) and the figure stay in step. Bones are drawn far
to near, the dancer's left side blue and right side orange, joints as round bone ends, the head
as a disc; each frame names the step it shows unless ``show_steps`` is off (a study's videos).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from choreo.baselines.motion.sequence import DanceMotion


@dataclass(frozen=True)
class VideoConfig:
    width_px: int = 640
    height_px: int = 480
    margin: float = 0.08  # share of the frame left free on each side
    line_px: int = 0  # bone width; 0: fitted to the figure's size (about 1/45 of its height)
    background: tuple[int, int, int] = (250, 250, 250)
    floor_colour: tuple[int, int, int] = (205, 210, 218)
    trunk_colour: tuple[int, int, int] = (45, 45, 60)
    left_colour: tuple[int, int, int] = (30, 90, 200)  # the dancer's left
    right_colour: tuple[int, int, int] = (225, 110, 20)  # the dancer's right
    bone_colour: tuple[int, int, int] = (30, 60, 160)  # kept for callers that set it: the trunk's colour when set
    joint_colour: tuple[int, int, int] = (200, 40, 40)
    show_steps: bool = True
    label: str = ""  # drawn at the top right (a study's blinded letter)


@dataclass(frozen=True)
class Camera:
    azimuth_deg: float = 30.0  # turned from the front toward the dancer's right
    elevation_deg: float = 15.0  # above the floor, looking down
    scale_px_per_mm: float = 0.2
    floor_row_px: float = 420.0  # where the floor under the camera's centre is drawn
    follow_s: float = 1.0  # the centre is the root's floor position smoothed over this long [s]
    grid_mm: float = 500.0  # floor lines every this many mm

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(right, up, depth): unit vectors in the lab frame of the screen's right, its up and away from the camera."""
        a, e = np.radians(self.azimuth_deg), np.radians(self.elevation_deg)
        right = np.array([np.cos(a), np.sin(a), 0.0])
        ahead = np.array([-np.sin(a), np.cos(a), 0.0])  # horizontal, away from the camera
        up = np.array([0.0, 0.0, 1.0]) * np.cos(e) + ahead * np.sin(e)
        depth = ahead * np.cos(e) - np.array([0.0, 0.0, 1.0]) * np.sin(e)
        return right, up, depth


def video_frame_count(d: DanceMotion) -> int:
    """Frames of the video: the music from 0 s to the dance's last frame, at the dance's rate."""
    return int(round(d.start_s * d.fps)) + d.n_frames


def follow_centre(root_mm: np.ndarray, fps: float, follow_s: float) -> np.ndarray:
    """(n_frames, 3) the camera's centre [mm]: the root's floor position (z = 0), a moving average over
    ``follow_s`` seconds, the ends held."""
    c = np.asarray(root_mm, dtype=np.float64).copy()
    c[:, 2] = 0.0
    half = max(int(round(follow_s * fps / 2)), 0)
    if half == 0 or len(c) < 2:
        return c
    padded = np.concatenate([np.repeat(c[:1], half, axis=0), c, np.repeat(c[-1:], half, axis=0)])
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    return np.stack([np.convolve(padded[:, i], kernel, mode="valid") for i in range(3)], axis=1)


def camera_for(dances: Sequence[DanceMotion], cfg: VideoConfig = VideoConfig(), **view: float) -> Camera:
    """One camera for ``dances`` (the systems of one song): its scale fits every pose of every dance in the frame
    (see the module docstring); ``view`` sets the other fields (``azimuth_deg=0`` for the front)."""
    base = Camera(**view)
    right, up, _ = base.basis()
    u_extent, v_top = 1.0, 1.0  # [mm] half-width about the centre, height above the floor line
    v_bottom = 0.0
    for d in dances:
        centres = d.joint_centres_mm()  # (n_frames, n_joints, 3) [mm]
        rel = centres - follow_centre(d.root_position_mm, d.fps, base.follow_s)[:, None, :]
        ok = np.isfinite(rel).all(axis=-1)
        if not ok.any():
            continue
        u, v = rel[ok] @ right, rel[ok] @ up
        u_extent = max(u_extent, float(np.abs(u).max()))
        v_top, v_bottom = max(v_top, float(v.max())), min(v_bottom, float(v.min()))
    w, h = cfg.width_px, cfg.height_px
    usable_w, usable_h = w * (1 - 2 * cfg.margin), h * (1 - 2 * cfg.margin)
    scale = min(usable_w / 2 / u_extent, usable_h / (v_top - v_bottom))
    floor_row = h * cfg.margin + v_top * scale + (usable_h - (v_top - v_bottom) * scale) / 2
    return Camera(**(view | {"scale_px_per_mm": float(scale), "floor_row_px": float(floor_row)}))


def _sides(joints: tuple[str, ...]) -> list[str]:
    """Per joint: left, right or trunk, from its name (LKnee, RWrist, ... as in the clips' skeleton)."""
    out = []
    for name in joints:
        if len(name) > 1 and name[0] in "LR" and name[1].isupper():
            out.append("left" if name[0] == "L" else "right")
        elif name.lower().startswith(("left", "l_")):
            out.append("left")
        elif name.lower().startswith(("right", "r_")):
            out.append("right")
        else:
            out.append("trunk")
    return out


def _floor_lines(centre_mm: np.ndarray, cam: Camera, reach_mm: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Floor grid segments (lab points, z = 0) around ``centre_mm``, on the lab's grid so they stay put as the
    camera moves."""
    g = cam.grid_mm
    lo_x, hi_x = np.floor((centre_mm[0] - reach_mm) / g) * g, np.ceil((centre_mm[0] + reach_mm) / g) * g
    lo_y, hi_y = np.floor((centre_mm[1] - reach_mm) / g) * g, np.ceil((centre_mm[1] + reach_mm) / g) * g
    lines = [(np.array([x, lo_y, 0.0]), np.array([x, hi_y, 0.0])) for x in np.arange(lo_x, hi_x + g / 2, g)]
    lines += [(np.array([lo_x, y, 0.0]), np.array([hi_x, y, 0.0])) for y in np.arange(lo_y, hi_y + g / 2, g)]
    return lines


def render_frames(
    d: DanceMotion, steps: list[str], cfg: VideoConfig = VideoConfig(), camera: Camera | None = None
) -> Iterator[np.ndarray]:
    """Yield the video's frames, each ``(height_px, width_px, 3)`` uint8 RGB (see the module docstring).

    ``camera``: the one every dance of a song is drawn with (:func:`camera_for`); by default one fitted to ``d``.
    """
    from PIL import Image, ImageDraw

    cam = camera if camera is not None else camera_for([d], cfg)
    right, up, depth = cam.basis()
    centres = d.joint_centres_mm()  # (n_frames, n_joints, 3) [mm]
    follow = follow_centre(d.root_position_mm, d.fps, cam.follow_s)  # (n_frames, 3) [mm]
    w, h = cfg.width_px, cfg.height_px
    s = cam.scale_px_per_mm

    def to_px(points_mm: np.ndarray, centre_mm: np.ndarray) -> np.ndarray:  # (..., 3) -> (..., 2)
        rel = points_mm - centre_mm
        return np.stack([w / 2 + (rel @ right) * s, cam.floor_row_px - (rel @ up) * s], axis=-1)

    sides = _sides(d.joints)
    trunk = cfg.trunk_colour if cfg.bone_colour == VideoConfig.bone_colour else cfg.bone_colour
    colour = {"left": cfg.left_colour, "right": cfg.right_colour, "trunk": trunk}
    bones = [(j, p) for j, p in enumerate(d.parents) if p >= 0]
    head = d.joints.index("Head") if "Head" in d.joints else None
    finite_z = centres[..., 2][np.isfinite(centres[..., 2])]
    figure_px = (float(finite_z.max()) if finite_z.size else 1700.0) * s
    line = cfg.line_px or max(3, int(round(figure_px / 45)))
    reach = max(w, h) / s  # floor drawn as far as the frame can show [mm]
    lead = int(round(d.start_s * d.fps))
    for k in range(video_frame_count(d)):
        f = min(max(k - lead, 0), d.n_frames - 1)
        img = Image.new("RGB", (w, h), cfg.background)
        draw = ImageDraw.Draw(img)
        c = follow[f]
        for a, b in _floor_lines(c, cam, reach):
            pa, pb = to_px(a, c), to_px(b, c)
            draw.line([tuple(pa), tuple(pb)], fill=cfg.floor_colour, width=1)
        root_floor = to_px(np.array([d.root_position_mm[f, 0], d.root_position_mm[f, 1], 0.0]), c)
        rx, ry = 0.16 * figure_px, 0.04 * figure_px
        draw.ellipse([root_floor[0] - rx, root_floor[1] - ry, root_floor[0] + rx, root_floor[1] + ry], fill=(225,) * 3)
        p = to_px(centres[f], c)  # (n_joints, 2) [px]
        z = centres[f] @ depth  # (n_joints,) away from the camera [mm]
        ok = np.isfinite(p).all(axis=1) & np.isfinite(z)
        drawn = sorted((b for b in bones if ok[b[0]] and ok[b[1]]), key=lambda b: -(z[b[0]] + z[b[1]]))
        r = line / 2
        for j, q in drawn:
            col = colour[sides[j]]
            draw.line([tuple(p[q]), tuple(p[j])], fill=col, width=line)
            for x, y in (p[q], p[j]):
                draw.ellipse([x - r, y - r, x + r, y + r], fill=col)
        if head is not None and ok[head]:
            hr = max(line * 1.2, 0.04 * figure_px)
            x, y = p[head]
            draw.ellipse([x - hr, y - hr, x + hr, y + hr], fill=colour["trunk"])
        if cfg.show_steps:
            st = int(d.step_of_frame[f])
            label = "before the dance" if k < lead else f"step {st + 1}: {steps[st] if st < len(steps) else ''}"
            draw.text((10, 10), f"{k / d.fps:6.2f} s  {label}", fill=(0, 0, 0))
        else:
            draw.text((10, 10), f"{k / d.fps:6.2f} s", fill=(0, 0, 0))
        if cfg.label:
            draw.text((w - 10 - 8 * len(cfg.label), 10), cfg.label, fill=(0, 0, 0))
        yield np.asarray(img)
