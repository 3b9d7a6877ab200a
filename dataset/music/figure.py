"""The track figure: waveform envelope, activations, beats and downbeats, chromagram, CAU steps.

Pure: it takes arrays and returns a plotly figure; the app shows it, the CLI
writes it as HTML.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from choreo.dataset.music.extract import ACT_FPS, CHROMA_FPS, Activations
from choreo.dataset.music.grid import BeatGrid
from choreo.dataset.music.pipeline import PITCH_CLASSES
from choreo.dataset.music.placement import grid_beat_times

ENVELOPE_FPS = 100


def envelope(samples: np.ndarray, sample_rate_hz: int, fps: int = ENVELOPE_FPS) -> np.ndarray:
    """(n_frames,) RMS of the mono signal in frames of 1/fps s."""
    x = np.asarray(samples, dtype=np.float32)
    if x.ndim == 2:
        x = x.mean(axis=1)
    hop = max(1, int(sample_rate_hz // fps))
    n = len(x) // hop
    if n == 0:
        return np.zeros(0, dtype=np.float32)
    return np.sqrt(np.mean(x[: n * hop].reshape(n, hop) ** 2, axis=1))


def _vlines(times: np.ndarray, lo: float, hi: float) -> tuple[list, list]:
    xs, ys = [], []
    for t in times:
        xs += [float(t), float(t), None]
        ys += [lo, hi, None]
    return xs, ys


def step_times(grid: BeatGrid, grid_offset_beat: int, steps: pd.DataFrame) -> pd.DataFrame:
    """Start and end time of each step placed on the grid [s]; beyond the grid the period extends it (see placement)."""
    b = steps["start_beat"].to_numpy(np.int64)
    n = steps["n_beats"].to_numpy(np.int64)
    starts = grid_beat_times(grid.times_s, grid_offset_beat + b)
    ends = grid_beat_times(grid.times_s, grid_offset_beat + b + n)
    return steps.assign(start_s=[float(x) for x in starts], end_s=[float(x) for x in ends])


ROW_HEIGHTS = {"waveform": 0.2, "activations": 0.35, "chroma": 0.3, "steps": 0.15}  # shares of a full figure


def figure_rows(
    env: np.ndarray | None, act: Activations | None, grid: BeatGrid | None, steps: pd.DataFrame | None
) -> list[str]:
    """The rows :func:`track_figure` draws: a part that is missing gets none (a track whose features were never
    computed shows no empty chroma band), and a grid without activations gets a short row of beat marks."""
    return (
        (["waveform"] if (env is not None and env.size > 0) or (act is None and grid is None) else [])
        + (["activations"] if act is not None or (grid is not None and len(grid)) else [])
        + (["chroma"] if act is not None and act.chroma.size > 0 else [])
        + (["steps"] if steps is not None and grid is not None else [])
    )


def row_heights(rows: list[str], act: Activations | None) -> list[float]:
    """Each row's share of a full four-row figure; beat marks alone need less than activations."""
    return [0.12 if r == "activations" and act is None else ROW_HEIGHTS[r] for r in rows]


def track_figure(
    title: str,
    duration_s: float,
    env: np.ndarray | None = None,
    act: Activations | None = None,
    grid: BeatGrid | None = None,
    steps: pd.DataFrame | None = None,
    grid_offset_beat: int = 0,
) -> go.Figure:
    """The figure of one track; any part may be missing (see :func:`figure_rows`)."""
    rows = figure_rows(env, act, grid, steps)
    has_env, has_chroma = "waveform" in rows and env is not None, "chroma" in rows
    titles = {"activations": "Activations" if act is not None else "Beats"}
    fig = make_subplots(
        rows=len(rows),
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.03,
        row_heights=row_heights(rows, act),
        subplot_titles=[titles.get(r, r.capitalize()) for r in rows],
    )
    row = {name: i + 1 for i, name in enumerate(rows)}
    if has_env and env is not None:
        tt = np.arange(env.size) / ENVELOPE_FPS
        fig.add_trace(
            go.Scatter(x=tt, y=env, mode="lines", name="RMS", line=dict(width=1, color="#555"), fill="tozeroy"),
            row=row["waveform"],
            col=1,
        )
    if act is not None:
        ta = np.arange(act.beat.size) / ACT_FPS
        fig.add_trace(
            go.Scatter(x=ta, y=act.beat, mode="lines", name="beat activation", line=dict(width=1, color="#1f77b4")),
            row=row["activations"],
            col=1,
        )
        fig.add_trace(
            go.Scatter(
                x=ta,
                y=act.onset,
                mode="lines",
                name="onset activation",
                line=dict(width=1, color="#ff7f0e"),
                opacity=0.7,
            ),
            row=row["activations"],
            col=1,
        )
        if has_chroma:
            tc = np.arange(act.chroma.shape[0]) / CHROMA_FPS
            fig.add_trace(
                go.Heatmap(
                    x=tc, y=list(PITCH_CLASSES), z=act.chroma.T, colorscale="Viridis", showscale=False, name="chroma"
                ),
                row=row["chroma"],
                col=1,
            )
    if grid is not None and len(grid):
        down = grid.beat_in_bar == 1
        xs, ys = _vlines(grid.times_s[~down], 0, 1)
        fig.add_trace(
            go.Scatter(x=xs, y=ys, mode="lines", name="beats", line=dict(width=1, color="rgba(0,0,0,0.35)")),
            row=row["activations"],
            col=1,
        )
        if down.any():
            xs, ys = _vlines(grid.times_s[down], 0, 1)
            fig.add_trace(
                go.Scatter(x=xs, y=ys, mode="lines", name="downbeats", line=dict(width=2, color="#d62728")),
                row=row["activations"],
                col=1,
            )
    if "steps" in row and grid is not None and steps is not None:  # the row is there only with both
        placed = step_times(grid, grid_offset_beat, steps)
        colors = ["#c7c7c7" if c == "NIL" else "#9edae5" if i % 2 else "#17becf" for i, c in enumerate(placed["cau"])]
        fig.add_trace(
            go.Bar(
                base=placed["start_s"],
                x=placed["end_s"] - placed["start_s"],
                y=["steps"] * len(placed),
                orientation="h",
                text=placed["cau"],
                textposition="inside",
                insidetextanchor="middle",
                marker=dict(color=colors, line=dict(width=1, color="white")),
                name="CAU steps",
                customdata=np.stack([placed["start_beat"], placed["n_beats"]], axis=1),
                hovertemplate="%{text}: beat %{customdata[0]}, %{customdata[1]} beats<br>%{base:.2f} s<extra></extra>",
            ),
            row=row["steps"],
            col=1,
        )
    if "activations" in row and act is None:  # beat marks only: their 0..1 height means nothing
        fig.update_yaxes(showticklabels=False, showgrid=False, row=row["activations"], col=1)
    fig.update_xaxes(range=[0, duration_s], title_text="time [s]", row=len(rows), col=1)
    fig.update_layout(
        title=title,
        height=220 * len(rows),
        showlegend=True,
        legend=dict(orientation="h"),
        margin=dict(l=50, r=20, t=60, b=40),
    )
    return fig
