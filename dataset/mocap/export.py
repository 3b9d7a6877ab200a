"""A clip's (or C3D file's) motion written out: BVH, C3D (markers or joint centres), HTML animation."""

from __future__ import annotations

from pathlib import Path

from choreo.dataset.mocap import skeleton as sk
from choreo.dataset.mocap.bvh import to_bvh
from choreo.dataset.mocap.clips import resolve_target
from choreo.dataset.mocap.ingest import file_row, load_markers
from choreo.dataset.mocap.io import MocapError, write_bvh, write_c3d, write_html
from choreo.dataset.mocap.roles import fill_file
from choreo.dataset.mocap.skeleton_store import load_skeleton
from choreo.dataset.store import Dataset


def export_bvh(
    ds: Dataset,
    name: str,
    out: Path,
    unit: str = "cm",
    settings: sk.SolveSettings = sk.SolveSettings(),
    mapping: dict[str, str] | None = None,
) -> tuple[int, tuple[str, ...]]:
    """Write a clip's (or file's) skeleton motion as BVH. Returns (frames, what was not solved)."""
    scale = {"mm": 1.0, "cm": 0.1, "m": 0.001}
    if unit not in scale:
        raise MocapError(f"BVH unit must be one of {sorted(scale)}, got {unit!r}")
    tg = resolve_target(ds, name)
    motion = load_skeleton(ds, tg.c3d_id, settings, mapping).slice(tg.start, tg.end)
    write_bvh(out, to_bvh(motion, scale[unit]))
    return motion.n_frames, motion.unsolved


def export_c3d(
    ds: Dataset,
    name: str,
    out: Path,
    what: str = "markers",
    settings: sk.SolveSettings = sk.SolveSettings(),
    mapping: dict[str, str] | None = None,
    filled: bool = False,
) -> int:
    """Write a clip's markers (as stored, or gap-filled) or joint centres as a C3D file. Returns frames."""
    tg = resolve_target(ds, name)
    fr = file_row(ds, tg.c3d_id)
    if what == "joints":
        m = load_skeleton(ds, tg.c3d_id, settings, mapping)
        labels, pts = list(m.joints), m.joint_centres_mm
    elif what == "markers":
        d, _ = load_markers(ds, tg.c3d_id)
        if filled:
            labels, pts = list(sk.PLUG_IN_GAIT_ROLES), fill_file(d, settings.fill, mapping).positions_mm
        else:
            labels, pts = list(d.labels), d.positions_mm
    else:
        raise MocapError(f"export-c3d exports 'markers' or 'joints', got {what!r}")
    write_c3d(out, labels, pts[tg.start : tg.end], float(fr["frame_rate_hz"]))
    return tg.end - tg.start


def plot(
    ds: Dataset,
    name: str,
    out: Path,
    what: str = "skeleton",
    max_frames: int = 200,
    settings: sk.SolveSettings = sk.SolveSettings(),
    mapping: dict[str, str] | None = None,
) -> int:
    """Write a plotly 3D animation (markers or skeleton) of a clip or file as HTML. Returns frames shown."""
    from choreo.dataset.mocap.plot import animation_figure

    tg = resolve_target(ds, name)
    fr = file_row(ds, tg.c3d_id)
    fps = float(fr["frame_rate_hz"])
    if what == "skeleton":
        m = load_skeleton(ds, tg.c3d_id, settings, mapping)
        fig = animation_figure(
            m.joint_centres_mm[tg.start : tg.end],
            m.joints,
            fps,
            bones=sk.bones(m),
            first_frame=tg.start,
            max_frames=max_frames,
            title=f"{name}: skeleton",
        )
    elif what == "markers":
        d, _ = load_markers(ds, tg.c3d_id)
        fig = animation_figure(
            d.positions_mm[tg.start : tg.end],
            d.labels,
            fps,
            first_frame=tg.start,
            max_frames=max_frames,
            title=f"{name}: markers",
        )
    else:
        raise MocapError(f"plot draws 'markers' or 'skeleton', got {what!r}")
    write_html(out, fig)
    return len(fig.frames)
