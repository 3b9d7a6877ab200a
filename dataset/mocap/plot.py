"""Plotly 3D animations of markers or a skeleton, with a frame slider (pure: returns a figure)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # plotly is imported when a figure is drawn: it takes a second
    import plotly.graph_objects as go


def animation_figure(
    points_mm: np.ndarray,
    labels: tuple[str, ...] | list[str],
    frame_rate_hz: float,
    *,
    bones: list[tuple[int, int]] | None = None,
    first_frame: float = 0.0,
    max_frames: int = 200,
    title: str = "",
    follow_mm: float | None = None,
) -> go.Figure:
    """A plotly ``Figure`` animating ``points_mm`` (n_frames, n_points, 3) [mm] over a frame slider.

    ``bones`` are (i, j) point pairs drawn as lines (a skeleton). Long takes are
    subsampled to at most ``max_frames`` animation frames so the HTML stays small;
    slider steps are labelled with the mocap frame (``first_frame`` + index) and time.

    ``follow_mm``: a camera that follows a dancer who travels. Each frame then shows a
    square floor window this wide [mm] around the body's horizontal middle (smoothed over
    half a second, so the floor does not shake with each step) instead of the whole path,
    in which a dance that crosses the room leaves the body a few pixels tall.
    """
    import plotly.graph_objects as go

    p = np.asarray(points_mm, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[1] != len(labels):
        raise ValueError(f"points must have shape (n_frames, {len(labels)}, 3), got {p.shape}")
    if p.shape[0] == 0:
        raise ValueError("nothing to draw: no frames")
    if not frame_rate_hz > 0:
        raise ValueError(f"frame rate must be positive, got {frame_rate_hz} Hz")
    step = max(1, int(np.ceil(p.shape[0] / max_frames)))
    shown = np.arange(0, p.shape[0], step)
    finite = p[np.isfinite(p).all(axis=2)]
    lo, hi = (finite.min(axis=0), finite.max(axis=0)) if finite.size else (np.zeros(3), np.ones(3))
    pad = 0.05 * float(np.max(hi - lo) + 1.0)

    def traces(k: int) -> list:
        q = p[k]
        out = [
            go.Scatter3d(
                x=q[:, 0],
                y=q[:, 1],
                z=q[:, 2],
                mode="markers",
                text=list(labels),
                hoverinfo="text",
                marker={"size": 3, "color": "#1f77b4"},
                name="points",
            )
        ]
        if bones:
            xs, ys, zs = [], [], []
            for i, j in bones:
                xs += [q[i, 0], q[j, 0], None]
                ys += [q[i, 1], q[j, 1], None]
                zs += [q[i, 2], q[j, 2], None]
            out.append(
                go.Scatter3d(
                    x=xs,
                    y=ys,
                    z=zs,
                    mode="lines",
                    line={"width": 4, "color": "#d62728"},
                    name="bones",
                    hoverinfo="skip",
                )
            )
        return out

    windows = None
    if follow_mm is not None:
        if not follow_mm > 0:
            raise ValueError(f"the followed window must be wider than 0 mm, got {follow_mm}")
        with np.errstate(invalid="ignore"):
            mid = np.nanmean(np.where(np.isfinite(p[:, :, :2]), p[:, :, :2], np.nan), axis=1)  # (n_frames, 2)
        known = np.isfinite(mid).all(axis=1)
        if known.any():  # frames without a finite point take the nearest known middle
            idx = np.arange(len(mid))
            mid = np.stack([np.interp(idx, idx[known], mid[known, d]) for d in range(2)], axis=1)
            half_s = max(1, int(round(frame_rate_hz / 4)))
            kernel = np.ones(2 * half_s + 1) / (2 * half_s + 1)
            padded = np.pad(mid, ((half_s, half_s), (0, 0)), mode="edge")
            mid = np.stack([np.convolve(padded[:, d], kernel, mode="valid") for d in range(2)], axis=1)
            h = float(follow_mm) / 2.0
            windows = {int(k): ([mid[k, 0] - h, mid[k, 0] + h], [mid[k, 1] - h, mid[k, 1] + h]) for k in shown}

    def frame_layout(k: int) -> dict | None:
        if windows is None:
            return None
        wx, wy = windows[k]
        return {"scene": {"xaxis": {"range": wx}, "yaxis": {"range": wy}}}

    frames = [go.Frame(data=traces(int(k)), name=str(int(k)), layout=frame_layout(int(k))) for k in shown]
    steps = [
        {
            "method": "animate",
            "label": f"{first_frame + k:g} ({k / frame_rate_hz:.2f} s)",
            "args": [
                [str(int(k))],
                {"mode": "immediate", "frame": {"duration": 0, "redraw": True}, "transition": {"duration": 0}},
            ],
        }
        for k in shown
    ]
    dt_ms = 1000.0 * step / frame_rate_hz
    fig = go.Figure(data=traces(int(shown[0])), frames=frames)
    x0, y0 = windows[int(shown[0])] if windows else ([lo[0] - pad, hi[0] + pad], [lo[1] - pad, hi[1] + pad])
    fig.update_layout(
        title=title,
        scene={
            "xaxis": {"range": x0, "title": "x [mm]"},
            "yaxis": {"range": y0, "title": "y [mm]"},
            "zaxis": {"range": [lo[2] - pad, hi[2] + pad], "title": "z [mm]"},
            "aspectmode": "data",
        },
        updatemenus=[
            {
                "type": "buttons",
                "showactive": False,
                "buttons": [
                    {
                        "label": "play",
                        "method": "animate",
                        "args": [None, {"frame": {"duration": dt_ms, "redraw": True}, "fromcurrent": True}],
                    },
                    {
                        "label": "pause",
                        "method": "animate",
                        "args": [[None], {"mode": "immediate", "frame": {"duration": 0}}],
                    },
                ],
            }
        ],
        sliders=[{"steps": steps, "currentvalue": {"prefix": "frame "}}],
    )
    return fig
