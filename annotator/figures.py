"""The Annotate page's track figure as the browser gets it: plotly JSON built once per dance, the steps, the draft
and the beat cursor put into a copy each rerun; what a click on it picked; 3D skeleton figures framed.

The figure is drawn as two charts on one time axis (:mod:`choreo.annotator.twin_charts`).
"""

from __future__ import annotations

import hashlib

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import streamlit as st

from choreo.annotator import state
from choreo.annotator.text import plain, plain_code, plain_html
from choreo.annotator.twin_charts import CURSOR_SHAPE, DRAFT_TRACE, split_figure
from choreo.dataset import editing
from choreo.dataset.music.figure import step_times, track_figure
from choreo.dataset.music.placement import grid_beat_times

BEATS_TRACE = "dance beats"  # the clickable beat marks on the steps row
STEPS_TRACE = "CAU steps"
AXES = ("seconds", "dance beats", "bars")  # what the x axis of the steps row can count


class PlainFigure(go.Figure):
    """A figure already in plotly's JSON form (``spec``), which ``st.plotly_chart`` sends as it is.

    Given a dict, ``st.plotly_chart`` rebuilds it through plotly's object model to check
    it, and given a ``go.Figure`` it deep-copies it: on a 5-minute track either costs
    more than the rest of a rerun. The figure's static part is built (and checked) once
    per dance and cached; each rerun only puts the steps and the cursor into a copy.
    """

    def __init__(self, spec: dict, music: PlainFigure | None = None, note: str = ""):
        super().__init__()
        self._spec = spec
        self._music = music
        self._note = note

    @property
    def music(self) -> PlainFigure | None:
        """The chart of the music rows drawn above this one (see :func:`split_figure`), or None."""
        return self._music

    def to_dict(self) -> dict:
        return self._spec

    @property
    def note(self) -> str:
        """A line (Markdown) shown above the music rows: what the figure lacks, and how to get it ("" when nothing)."""
        return self._note

    @property
    def names(self) -> list[str | None]:
        return [d.get("name") for d in self._spec["data"]]


def _grid_key(grid) -> str:
    if grid is None:
        return ""
    return hashlib.sha1(
        np.ascontiguousarray(grid.times_s, dtype=float).tobytes() + np.ascontiguousarray(grid.beat_in_bar).tobytes()
    ).hexdigest()


def _static_figure(
    title: str,
    duration_s: float,
    env,
    act,
    grid,
    offset: int,
    start_beat: int | None,
    show_steps: bool,
    axis: str,
    height: int,
    uirevision: str,
) -> dict:
    """Everything in the figure but the steps, the draft and the cursor, as plotly JSON (built once per key by
    :func:`_static_parts`)."""
    placeholder = pd.DataFrame(
        {"cau": ["NIL"], "n_beats": [1], "start_beat": [0]}
    )  # its trace's style; the steps come per rerun
    fig = track_figure(title, duration_s, env, act, grid, placeholder if show_steps else None, offset)
    fig.update_layout(uirevision=uirevision, height=height)
    thin_lines(fig)
    if grid is None:
        return fig.to_dict()
    n_rows = len(fig._grid_ref)
    t = grid.times_s
    first = offset if start_beat is None else 0
    beats = np.arange(first, len(t))
    dance_beats = beats - first
    bars = np.cumsum(grid.beat_in_bar == 1)[beats]
    if show_steps:
        fig.add_trace(
            go.Scatter(
                # A lane of their own above the steps, so a click on a step picks the step, not the beat under it.
                x=t[beats].astype(np.float32),
                y=["beats"] * len(beats),
                mode="markers",
                name=BEATS_TRACE,
                showlegend=False,
                marker=dict(
                    symbol="line-ns-open",
                    size=16,
                    color=np.where(grid.beat_in_bar[beats] == 1, "#d62728", "rgba(0,0,0,0.45)"),
                    line=dict(width=2),
                ),
                customdata=np.stack([dance_beats, bars, grid.beat_in_bar[beats]], axis=1).astype(np.int32),
                hovertemplate=(
                    "grid beat %{customdata[0]}" if start_beat is not None else "dance beat %{customdata[0]}"
                )
                + " (bar %{customdata[1]}, beat %{customdata[2]})<br>%{x:.3f} s<extra></extra>",
                unselected=dict(marker=dict(opacity=1)),
                selected=dict(marker=dict(color="#2ca02c")),
            ),
            row=n_rows,
            col=1,
        )
        fig.update_yaxes(categoryorder="array", categoryarray=["steps", "beats"], row=n_rows, col=1)
        for tr_ in fig.data:
            if tr_.name == STEPS_TRACE:
                tr_.update(unselected=dict(marker=dict(opacity=1)), selected=dict(marker=dict(opacity=1)))
    if axis != "seconds":
        every = max(1, int(np.ceil(len(beats) / 60)))
        if axis == "bars":
            keep = grid.beat_in_bar[beats] == 1
            vals, text = t[beats][keep], [str(b) for b in bars[keep]]
            title_x = "bar"
        else:
            keep = dance_beats % (every * (4 if every > 1 else 1)) == 0
            vals, text = t[beats][keep], [str(b) for b in dance_beats[keep]]
            title_x = "grid beat" if start_beat is not None else "dance beat"
        fig.update_xaxes(tickmode="array", tickvals=vals, ticktext=text, title_text=title_x, row=n_rows, col=1)
    # One range per dance (not per revision): a later edit leaves the user's zoom and scroll alone. A dance opens
    # with the whole of the music in view from a little before its start (the new-dance form: all of it), so the
    # first look shows where the music goes; the wheel then zooms in.
    pad = 2 * grid.period_s()
    x0 = float(t[min(offset if start_beat is None else 0, len(t) - 1)])
    end = max(float(duration_s), float(t[-1]), x0 + 12.0)
    fig.update_xaxes(range=[0.0 if start_beat is not None else max(0.0, x0 - pad), end])
    fig.update_layout(selectdirection="h")  # a box selects along time: a run of steps
    return fig.to_dict()


@st.cache_resource(show_spinner=False, max_entries=16)
def _static_parts(
    title: str,
    duration_s: float,
    env_key: str,
    _env,
    act_key: str,
    _act,
    grid_key: str,
    _grid,
    offset: int,
    start_beat: int | None,
    show_steps: bool,
    axis: str,
    height: int,
    uirevision: str,
) -> tuple[dict, dict | None]:
    """:func:`split_figure` of :func:`_static_figure` (cached: the same dicts each rerun, never to be changed;
    ``_env``, ``_act``, ``_grid`` are named by their keys)."""
    fig = _static_figure(title, duration_s, _env, _act, _grid, offset, start_beat, show_steps, axis, height, uirevision)
    return split_figure(fig, height, STEPS_TRACE)


def figure(
    tr: pd.Series,
    row: pd.Series,
    specs,
    grid,
    place,
    duration_s,
    height: int | None = None,
    axis: str = "seconds",
    cursor_beat: int | None = None,
    start_beat: int | None = None,
    draft: list | None = None,
) -> PlainFigure:
    """The track figure with the steps, plus a mark on every grid beat from the dance's start that a click can pick.

    ``start_beat``: for a dance not created yet, the grid beat it would start on (marks
    then count grid beats from 0). The x range is set once per dance, so a zoom or
    scroll the user made stays across edits (plotly keeps UI state while ``uirevision``
    and the figure's own range are unchanged).
    """
    ds = state.dataset()
    env, env_key = None, ""
    if isinstance(tr["sha256"], str) and ds.resolve(str(tr["path"])).exists():
        try:
            env = state.envelope(str(ds.root), str(tr["path"]), str(tr["sha256"]))
            env_key = str(tr["sha256"])
        except Exception as exc:  # undecodable audio: the figure shows the rest, validation says why
            st.caption(f"audio not shown: {plain(exc)}")
    act, act_key = None, ""
    if isinstance(tr["sha256"], str):
        act_key = f"{tr['track_id']}:{state.features_version()}"
        act = state.activations(str(ds.root), state.features_version(), str(tr["track_id"]))
        act_key = act_key if act is not None else ""
    offset = place.offset_beat if place else 0
    show_steps = grid is not None and (len(specs) > 0 or start_beat is not None)
    title = plain_html(f"{tr['track_id']}: {row['name'] if row is not None else 'new dance'}")  # plotly reads HTML
    music, base = _static_parts(
        title,
        float(duration_s or float(grid.times_s[-1] if grid is not None else 1.0)),
        env_key,
        env,
        act_key,
        act,
        _grid_key(grid),
        grid,
        int(offset),
        None if start_beat is None else int(start_beat),
        bool(show_steps),
        axis,
        int(height or full_height(env, act, grid, show_steps)),
        str(row["choreography_id"]) if row is not None else "new",
    )
    if base is None:  # no steps row: one chart, the cursor on it
        music, base = None, music
    data, layout = list(base["data"]), dict(base["layout"])
    names = [d.get("name") for d in data]
    if show_steps:
        k = names.index(STEPS_TRACE)
        steps = pd.DataFrame(
            {
                "cau": [s.cau for s in specs],
                "n_beats": [s.n_beats for s in specs],
                "start_beat": editing.step_start_beats([s.n_beats for s in specs]) if specs else np.zeros(0, int),
            }
        )
        placed = step_times(grid, offset, steps)
        data[k] = {
            **data[k],
            "base": placed["start_s"].to_numpy(float),
            "x": (placed["end_s"] - placed["start_s"]).to_numpy(float),
            "y": ["steps"] * len(placed),
            "text": [plain_html(c) for c in placed["cau"]],
            "marker": {
                **data[k].get("marker", {}),
                "color": [
                    "#c7c7c7" if c == "NIL" else "#9edae5" if i % 2 else "#17becf" for i, c in enumerate(placed["cau"])
                ],
            },
            "customdata": np.stack([placed["start_beat"].to_numpy(int), placed["n_beats"].to_numpy(int)], axis=1),
        }
        xaxis, yaxis = data[k].get("xaxis", "x"), data[k].get("yaxis", "y")
        if draft:  # a model's draft, in a lane of its own under the steps, until it is accepted
            x0 = [
                float(x)
                for x in grid_beat_times(grid.times_s, np.array([offset + b for _, b, _ in draft], dtype=np.int64))
            ]
            x1 = [
                float(x)
                for x in grid_beat_times(grid.times_s, np.array([offset + b + n for _, b, n in draft], dtype=np.int64))
            ]
            data.append(
                {
                    "type": "bar",
                    "base": x0,
                    "x": list(np.subtract(x1, x0)),
                    "y": ["draft"] * len(draft),
                    "orientation": "h",
                    "name": DRAFT_TRACE,
                    "text": [plain_html(c) for c, _, _ in draft],
                    "textposition": "inside",
                    "insidetextanchor": "middle",
                    "marker": {
                        "color": "rgba(255,127,14,0.25)",
                        "line": {"width": 1, "color": "#ff7f0e"},
                        "pattern": {"shape": "/"},
                    },
                    "hovertemplate": "draft %{text}<extra></extra>",
                    "xaxis": xaxis,
                    "yaxis": yaxis,
                }
            )
            ykey = "yaxis" + yaxis[1:]
            layout[ykey] = {**layout.get(ykey, {}), "categoryarray": ["draft", "steps", "beats"]}
            # a third lane as tall as the other two, so the draft's CAU names fit inside its bars
            layout["height"] = int(layout.get("height", 150)) + DRAFT_LANE_PX
            layout["barmode"] = "overlay"  # grouped, two bar traces would each take half of every lane
    mark = start_beat if start_beat is not None else (offset + cursor_beat if cursor_beat is not None else None)
    if mark is not None and grid is not None:
        x = float(grid_beat_times(grid.times_s, np.array([mark]))[0])
        # One line over the steps chart (under the music chart, on its time axis): the beat cursor.
        layout["shapes"] = list(layout.get("shapes", ())) + [
            {
                "type": "line",
                "name": CURSOR_SHAPE,  # the zoom script follows it (twin_charts.ZOOM_JS)
                "xref": "x",
                "yref": "paper",
                "x0": x,
                "x1": x,
                "y0": 0,
                "y1": 1,
                "line": {"color": "#2ca02c", "width": 2, "dash": "dot"},
            }
        ]
    command = f"choreo features {ds.root} --tracks {tr['track_id']}"
    note = (
        f"No music features for {plain(tr['track_id'])} yet, so no activations or chroma: "
        f"*Extract features* on the Tracks page, or {plain_code(command)}, "
        "computes them from its audio."
        if act is None and isinstance(tr["sha256"], str)
        else ""
    )
    return PlainFigure({"data": data, "layout": layout}, PlainFigure(music) if music is not None else None, note)


DRAFT_LANE_PX = 45  # the steps chart's lanes (beats, steps) are about this tall each
FULL_HEIGHT_PX = 640  # the figure with every row: waveform, activations, chroma, steps


def full_height(env, act, grid, show_steps: bool) -> int:
    """The figure's height [px]: a track without features has fewer and shorter rows, so a shorter figure."""
    from choreo.dataset.music.figure import figure_rows, row_heights

    rows = figure_rows(env, act, grid, pd.DataFrame() if show_steps else None)
    return max(420, round(FULL_HEIGHT_PX * sum(row_heights(rows, act))))


def thin_lines(fig, max_points: int = 3000, max_columns: int = 1500) -> None:
    """Keep each long evenly sampled trace (a 5-minute envelope or activation is 30 000 points) to ``max_points``.

    A line keeps each bucket's maximum (onsets, beats and loud passages are the peaks;
    the envelope and activations never go below zero), sent as y values on an even
    step (``x0``/``dx``, no x array) as float32; the chromagram keeps each bucket's mean,
    in 256 shades. The figure sent after every edit shrinks from about 570 kB to about 110 kB.
    """
    for tr in fig.data:
        if tr.type == "heatmap" and tr.z is not None and tr.x is not None and len(tr.x) > max_columns:
            x, z = np.asarray(tr.x, dtype=float), np.asarray(tr.z, dtype=float)
            k = int(np.ceil(len(x) / max_columns))
            m = len(x) // k * k
            zb = z[:, :m].reshape(z.shape[0], -1, k).mean(axis=2)
            lo, hi = float(np.nanmin(zb)), float(np.nanmax(zb))
            # One byte a cell (plotly sends arrays as typed binary): 256 shades are all a colour scale shows.
            tr.z = np.round((zb - lo) / (hi - lo or 1.0) * 255).astype(np.uint8)
            tr.zmin, tr.zmax = 0, 255
            tr.x, tr.x0, tr.dx = None, float(x[0] + (x[k - 1] - x[0]) / 2), float((x[1] - x[0]) * k)
            continue
        if tr.type != "scatter" or tr.mode != "lines" or tr.x is None or len(tr.x) <= max_points:
            continue
        x, y = np.asarray(tr.x, dtype=float), np.asarray(tr.y, dtype=float)
        if np.isnan(y).any() or np.isnan(x).any():  # line breaks (the grid's beat lines) must stay
            continue
        step = np.diff(x)
        if not np.allclose(step, step[0], rtol=1e-6, atol=1e-9):
            continue
        k = int(np.ceil(len(x) / max_points))
        m = len(x) // k * k
        tr.y = y[:m].reshape(-1, k).max(axis=1).astype(np.float32)  # sent as binary: 4 bytes a point, not 8
        tr.x, tr.x0, tr.dx = None, float(x[0] + (x[k - 1] - x[0]) / 2), float(step[0] * k)


def figure_pick(event, names: list[str]) -> tuple[list[int], list[int], tuple[float, float] | None]:
    """(dance beats clicked, steps clicked, the box's time range [s] or None) from a plotly selection event; ``names``:
    the traces'."""
    sel = event.get("selection") if isinstance(event, dict) else getattr(event, "selection", None)
    if not sel:
        return [], [], False
    beats, steps = [], []
    for p in sel.get("points", []):
        name = (
            names[p["curve_number"]] if p.get("curve_number") is not None and p["curve_number"] < len(names) else None
        )
        cd = p.get("customdata")
        if isinstance(cd, dict):  # a numpy array arrives as a typed array: {"0": ..., "1": ...}
            cd = [cd[k] for k in sorted(cd, key=int)]
        if name == BEATS_TRACE and cd is not None:
            beats.append(int(cd[0]))
        elif name == STEPS_TRACE:
            steps.append(int(p["point_index"]))
    boxes = [b for b in sel.get("box", []) if len(b.get("x", [])) == 2]
    span = (min(boxes[-1]["x"]), max(boxes[-1]["x"])) if boxes else None
    return sorted(set(beats)), sorted(set(steps)), span


def fit_3d(fig):
    """Frame a 3D skeleton figure so the whole body shows, head and feet included.

    With ``aspectmode="data"`` a standing body's scene is a tall box, and plotly's default
    camera (eye at 1.25, 1.25, 1.25) sits so close that the top and bottom of it leave the
    view. The camera goes back and down to the body's middle height, at the box's proportions.
    """
    sc = fig.layout.scene
    try:
        spans = [float(ax.range[1] - ax.range[0]) for ax in (sc.xaxis, sc.yaxis, sc.zaxis)]
    except (TypeError, IndexError):
        return fig
    top = max(spans)
    ratio = dict(x=spans[0] / top, y=spans[1] / top, z=spans[2] / top)
    fig.update_layout(
        scene=dict(
            aspectmode="manual",
            aspectratio=ratio,
            camera=dict(eye=dict(x=1.2, y=1.2, z=0.3), center=dict(x=0, y=0, z=0), up=dict(x=0, y=0, z=1)),
        )
    )
    return fig
