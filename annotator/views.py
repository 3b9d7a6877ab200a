"""The Annotate page's views: render widgets and call the dataset layer (through :mod:`choreo.annotator.session` for
edits)."""

from __future__ import annotations

import html
import os
from pathlib import Path

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import streamlit as st

from choreo.annotator import session, state
from choreo.dataset import annotation, editing
from choreo.dataset.agreement import agreement
from choreo.dataset.choreography import current_row, history_of, restore_revision, steps_of
from choreo.dataset.editing import Delete, Duplicate, Insert, InsertNil, Move, Place, Replace
from choreo.dataset.music.figure import step_times, track_figure
from choreo.dataset.music.placement import dance_beat_times, extend_beat_times, grid_beat_times, placement
from choreo.dataset.store import ConflictError, DatasetError

TOKENS_IN_PALETTE = ("NIL", "HOLD")


def _steps_frame(specs, beat_times, warnings) -> pd.DataFrame:
    starts = editing.step_start_beats([s.n_beats for s in specs]) if specs else np.zeros(0, int)
    by_pos: dict[int, list[str]] = {}
    for w in warnings:
        if w.position is not None:
            by_pos.setdefault(w.position, []).append(w.code)
    return pd.DataFrame(
        {
            "step": range(len(specs)),
            "cau": [s.cau for s in specs],
            "start_beat": starts,
            "n_beats": [s.n_beats for s in specs],
            "start_s": [round(float(beat_times[b]), 2) for b in starts]
            if beat_times is not None
            else [None] * len(specs),
            "warnings": [", ".join(by_pos.get(i, [])) for i in range(len(specs))],
        }
    )


STEPS_TABLE_CSS = (
    ".choreo-steps-table{max-height:400px;overflow:auto;border:1px solid rgba(49,51,63,.2);border-radius:.5rem}"
    ".choreo-steps-table table{border-collapse:collapse;width:100%;font-size:14px}"
    ".choreo-steps-table th{position:sticky;top:0;background:#f8f9fb;text-align:left;font-weight:400;color:#555}"
    ".choreo-steps-table th,.choreo-steps-table td{padding:4px 8px;border-bottom:1px solid rgba(49,51,63,.1)}"
    ".choreo-steps-table .num{text-align:right;font-variant-numeric:tabular-nums}"
)


def steps_table_html(df: pd.DataFrame) -> str:
    """The steps as a plain HTML table, scrolling past 400 px with its header kept.

    Not ``st.dataframe``: the Edit view only shows the steps (edits go through the
    figure and the buttons), and the grid's script modules (about 1.5 MB) cost a
    first load of the 5-minute track about 0.4 s of the browser's time.
    """
    numeric = [pd.api.types.is_numeric_dtype(df[c]) for c in df.columns]
    head = "".join(
        f"<th class='num'>{html.escape(str(c))}</th>" if n else f"<th>{html.escape(str(c))}</th>"
        for c, n in zip(df.columns, numeric)
    )

    def cell(v, num: bool) -> str:
        if v is None or (isinstance(v, float) and np.isnan(v)):
            text = ""
        else:
            text = f"{v:.2f}" if isinstance(v, float) else html.escape(str(v))
        return f"<td class='num'>{text}</td>" if num else f"<td>{text}</td>"

    body = "".join(
        "<tr>" + "".join(cell(v, n) for v, n in zip(row, numeric)) + "</tr>" for row in df.itertuples(index=False)
    )
    return (
        f"<style>{STEPS_TABLE_CSS}</style>"
        f"<div class='choreo-steps-table'><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>"
    )


@st.cache_resource(show_spinner=False, max_entries=8)
def palette_of(root: str, revision: int, dance_type: str) -> pd.DataFrame:
    """:func:`palette` per dataset revision (the same frame every rerun: filter it, never change it)."""
    return palette(state.tables_at(root, revision), dance_type)


def palette(t: dict, dance_type: str) -> pd.DataFrame:
    """The CAUs a dance of this type can use, with beats and clips."""
    caus, clips = t["caus"], t["clips"]
    stored = set(t["c3d_files"].loc[t["c3d_files"]["sha256"].notna(), "c3d_id"])
    mine = caus[(caus["dance_type"] == dance_type) | caus["cau"].isin(TOKENS_IN_PALETTE)]
    rows = []
    for r in mine.itertuples():
        cl = clips[clips["cau"] == r.cau]
        usable = cl[cl["c3d_id"].isin(stored)]
        clip_beats = sorted({int(b) for b in usable["n_beats"].dropna()})
        beats = int(r.n_beats) if pd.notna(r.n_beats) else (clip_beats[0] if clip_beats else 1)
        rows.append(
            {
                "cau": str(r.cau),
                "kind": str(r.kind),
                "beats": beats,
                "clips": len(usable),
                "clip_beats": "/".join(map(str, clip_beats)),
            }
        )
    df = pd.DataFrame(rows)
    if df.empty:
        return df

    def order(c: str) -> tuple:
        parts = c.split("-")
        return (
            (0, int(parts[1]), int(parts[2]))
            if len(parts) == 3 and parts[1].isdigit() and parts[2].isdigit()
            else (1, 0, 0)
        )

    return df.iloc[sorted(range(len(df)), key=lambda i: (order(df.iloc[i]["cau"]), df.iloc[i]["cau"]))].reset_index(
        drop=True
    )


BEATS_TRACE = "dance beats"  # the clickable beat marks on the steps row
STEPS_TRACE = "CAU steps"
DRAFT_TRACE = "model draft"
AXES = ("seconds", "dance beats", "bars")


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
        """A line shown above the music rows: what the figure lacks, and how to get it ("" when nothing)."""
        return self._note

    @property
    def names(self) -> list[str | None]:
        return [d.get("name") for d in self._spec["data"]]


def _grid_key(grid) -> str:
    import hashlib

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
    # One range per dance (not per revision): a later edit leaves the user's zoom and scroll alone.
    pad = 2 * grid.period_s()
    x0 = float(t[min(offset if start_beat is None else 0, len(t) - 1)])
    fig.update_xaxes(range=[max(0.0, x0 - pad), x0 + max(24 * grid.period_s(), 12.0)])
    fig.update_layout(selectdirection="h")  # a box selects along time: a run of steps
    return fig.to_dict()


MUSIC_META, STEPS_META = "choreo-music", "choreo-steps"  # layout.meta: the page's scripts find the two charts by it
# A button plotly draws but nobody sees (transparent, in the corner's margin): the zoom script below sets its
# arguments and clicks it, which is how a page script without plotly's module can set a chart's x range.
ZOOM_BUTTON = {
    "type": "buttons",
    "showactive": False,
    "x": 0.0,
    "y": 0.0,
    "xanchor": "right",
    "yanchor": "top",
    "pad": {"t": 0, "r": 0, "b": 0, "l": 0},
    "bgcolor": "rgba(0,0,0,0)",
    "bordercolor": "rgba(0,0,0,0)",
    "borderwidth": 0,
    "font": {"size": 1, "color": "rgba(0,0,0,0)"},
    "buttons": [{"label": " ", "method": "relayout", "args": [{}]}],
}
ZOOM_JS = (
    """
<script>
// Installed once per tab: the music chart and the steps chart under it show the same time span. A zoom or
// scroll on either is copied to the other; a steps chart drawn anew after an edit takes the music chart's span.
if (!window.__choreoZoom) {
  window.__choreoZoom = true;
  const charts = (meta) => [...document.querySelectorAll('.js-plotly-plot')]
    .filter(g => g.layout && g.layout.meta === meta && g.isConnected);
  const span = (g) => g._fullLayout && g._fullLayout.xaxis && g._fullLayout.xaxis.range
    ? g._fullLayout.xaxis.range.map(Number) : null;
  const same = (a, b) => a && b && Math.abs(a[0] - b[0]) < 1e-6 && Math.abs(a[1] - b[1]) < 1e-6;
  const setSpan = (g, r) => {
    const menu = g._fullLayout.updatemenus && g._fullLayout.updatemenus[0];
    const el = g.querySelector('.updatemenu-button');
    if (!menu || !el || !r || same(span(g), r)) return;
    menu.buttons[0].args = [{'xaxis.range': [r[0], r[1]]}];
    el.dispatchEvent(new MouseEvent('click', {bubbles: true}));
  };
  const pair = () => {
    const m = charts('"""
    + MUSIC_META
    + """').pop(), s = charts('"""
    + STEPS_META
    + """').pop();
    for (const g of [m, s]) {
      if (!g || g.__choreoZoomOn) continue;
      g.__choreoZoomOn = true;
      g.on('plotly_relayout', () => { const [a, b] = [g, g === m ? charts('"""
    + STEPS_META
    + """').pop() : charts('"""
    + MUSIC_META
    + """').pop()]; if (b) setSpan(b, span(a)); });
      if (g === s && m) setSpan(s, span(m));
    }
  };
  setInterval(pair, 200);
}
</script>
"""
)


def fixed_margins(layout: dict) -> dict:
    """``layout`` with every axis's ``automargin`` off.

    Streamlit's theme turns ``automargin`` on for every axis, and plotly then draws a
    chart, measures its tick labels and draws it again: on the steps chart that second
    pass is about half of what an edit costs the browser (a 61-step dance on a 5-minute
    track: about 190 ms per draw with it, 100 ms without, in Chromium). The figure sets
    its margins itself, wide enough for its labels, and with them fixed the music and
    steps charts' plot areas stay in line.
    """
    return {k: ({**v, "automargin": False} if k.startswith(("xaxis", "yaxis")) else v) for k, v in layout.items()}


def split_figure(spec: dict, height: int) -> tuple[dict, dict | None]:
    """(music, steps): a track figure's JSON cut into two charts, the music rows and the bottom (steps) row.

    Streamlit gives a chart a new element whenever its content changes, and the browser
    then draws it from scratch: with the music and the steps in one chart every edit
    redrew 5 minutes of waveform, activations and chroma. Cut in two, the music chart's
    content stays the same across edits (the browser keeps it as drawn) and only the
    small steps chart is drawn again. Both keep the figure's x range and margins, so their
    time axes line up. Without a steps row there is nothing to cut: (spec, None).
    """
    spec = {**spec, "layout": fixed_margins(spec["layout"])}
    layout = spec["layout"]
    ys = sorted((k for k in layout if k.startswith("yaxis")), key=lambda k: int(k[5:] or 1))
    if len(ys) < 2 or not any(d.get("name") == STEPS_TRACE for d in spec["data"]):
        return spec, None
    n = int(ys[-1][5:])
    y_n = f"y{n}"
    lo = min(layout[k]["domain"][0] for k in ys[:-1])  # the music rows' bottom, in the whole figure's paper units
    top = layout[ys[-1]]["domain"][1]

    def music_y(y: float) -> float:
        return (y - lo) / (1.0 - lo)

    plot_px = height - 100  # the whole figure's plot area (its margins: 60 above, 40 below)
    steps_px = max(90, round(plot_px * top))
    music = {k: v for k, v in layout.items() if not (k.startswith(("xaxis", "yaxis")) and k[5:] == str(n))}
    for k in list(music):
        if k.startswith("xaxis"):
            music[k] = {
                **{a: b for a, b in music[k].items() if a != "matches"},
                **({"matches": "x"} if k != "xaxis" else {}),
            }
        elif k.startswith("yaxis"):
            music[k] = {**music[k], "domain": [music_y(music[k]["domain"][0]), music_y(music[k]["domain"][1])]}
    titles = layout.get("annotations", [])
    music["annotations"] = [{**a, "y": music_y(a["y"])} for a in titles[:-1]]
    music.update(
        meta=MUSIC_META,
        updatemenus=[ZOOM_BUTTON],
        height=int(height - steps_px - 20 - 40),
        margin={**layout.get("margin", {}), "b": 10},
        legend={"orientation": "h", "y": 1.06, "yanchor": "bottom", "x": 1.0, "xanchor": "right"},
    )
    steps_layout = {
        k: v
        for k, v in layout.items()
        if not k.startswith(("xaxis", "yaxis")) and k not in ("annotations", "title", "legend")
    }
    steps_layout.update(
        xaxis={
            **{a: b for a, b in layout[f"xaxis{n}"].items() if a not in ("matches", "anchor", "domain")},
            "anchor": "y",
            "domain": [0.0, 1.0],
        },
        yaxis={
            **{a: b for a, b in layout[ys[-1]].items() if a not in ("anchor", "domain")},
            "anchor": "x",
            "domain": [0.0, 1.0],
        },
        annotations=[{**titles[-1], "y": 1.0}] if titles else [],
        meta=STEPS_META,
        updatemenus=[ZOOM_BUTTON],
        showlegend=False,
        height=steps_px + 20 + 40,
        margin={**layout.get("margin", {}), "t": 20},
    )
    music_data, steps_data = [], []
    for d in spec["data"]:
        if d.get("yaxis") == y_n:
            steps_data.append({**d, "xaxis": "x", "yaxis": "y"})
        else:
            music_data.append(d)
    return {"data": music_data, "layout": music}, {"data": steps_data, "layout": steps_layout}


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
    return split_figure(fig, height)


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
            st.caption(f"audio not shown: {exc}")
    act, act_key = None, ""
    if isinstance(tr["sha256"], str):
        act_key = f"{tr['track_id']}:{state.features_version()}"
        act = state.activations(str(ds.root), state.features_version(), str(tr["track_id"]))
        act_key = act_key if act is not None else ""
    offset = place.offset_beat if place else 0
    show_steps = grid is not None and (len(specs) > 0 or start_beat is not None)
    title = f"{tr['track_id']}: {row['name'] if row is not None else 'new dance'}"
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
            "text": list(placed["cau"]),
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
                    "text": [c for c, _, _ in draft],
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
                "xref": "x",
                "yref": "paper",
                "x0": x,
                "x1": x,
                "y0": 0,
                "y1": 1,
                "line": {"color": "#2ca02c", "width": 2, "dash": "dot"},
            }
        ]
    note = (
        f"No music features for {tr['track_id']} yet, so no activations or chroma: "
        f"*Extract features* on the Tracks page, or `choreo features {ds.root} --tracks {tr['track_id']}`, "
        "computes them from its audio."
        if act is None and isinstance(tr["sha256"], str)
        else ""
    )
    return PlainFigure({"data": data, "layout": layout}, PlainFigure(music) if music is not None else None, note)


FIGURE_CONFIG = {"scrollZoom": True, "displaylogo": False}
DRAFT_LANE_PX = 45  # the steps chart's lanes (beats, steps) are about this tall each
FULL_HEIGHT_PX = 640  # the figure with every row: waveform, activations, chroma, steps


def full_height(env, act, grid, show_steps: bool) -> int:
    """The figure's height [px]: a track without features has fewer and shorter rows, so a shorter figure."""
    from choreo.dataset.music.figure import figure_rows, row_heights

    rows = figure_rows(env, act, grid, pd.DataFrame() if show_steps else None)
    return max(420, round(FULL_HEIGHT_PX * sum(row_heights(rows, act))))


def show_music(fig: PlainFigure, key: str) -> None:
    """The figure's music chart alone (see :func:`split_figure`). The Edit view draws it outside its fragment: it
    does not change with an edit, so an edit neither sends it again (about 100 kB for a 5-minute track) nor has
    the browser redraw it."""
    if fig.music is not None:
        if fig.note:  # above the chart: under it, the line would part the music chart from the steps chart
            st.caption(fig.note)
        st.plotly_chart(fig.music, width="stretch", key=f"{key}_music", config=FIGURE_CONFIG)


def show_figure(fig: PlainFigure, key: str, with_music: bool = True, **kwargs) -> None:
    """The figure's two charts (see :func:`split_figure`), music above steps; ``kwargs`` (selection) go to the steps
    chart. ``with_music=False``: the music chart was drawn already (:func:`show_music`)."""
    if with_music:
        show_music(fig, key)
    st.plotly_chart(fig, width="stretch", key=key, config=FIGURE_CONFIG, **kwargs)
    if fig.music is None and fig.note:
        st.caption(fig.note)
    if fig.music is not None:  # links the zoom of the steps chart just drawn to the music chart's
        st.html(ZOOM_JS, unsafe_allow_javascript=True)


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


def on_new_start() -> None:
    """A click on the new dance's figure picks the grid beat it starts on."""
    beats = figure_pick(st.session_state.get("new_figure"), st.session_state.get("_new_traces", []))[0]
    if beats:
        st.session_state["new_start"] = beats[0]


def on_figure(ds, cid: str, ctx: session.SaveContext, autosave: bool, beat_times) -> None:
    """A click or box select on the Edit figure (runs before the page, so the page shows the result at once).

    A click on a beat moves the beat cursor there, or places the chosen CAU there when
    *click places* is on; a click on a step selects it; a box selects the run of steps in it.
    """
    ss = st.session_state
    beats, steps, box = figure_pick(ss.get("track_figure"), ss.get("_figure_traces", []))
    e: session.Edit = ss[session.key(cid)]
    specs = e.history.present
    starts = editing.step_start_beats([x.n_beats for x in specs]) if specs else np.zeros(0, int)
    if box is not None and beat_times is not None and specs:
        # A box takes the steps whose middle is inside it (plotly itself goes by a bar's end).
        ends = starts + np.array([x.n_beats for x in specs])
        t = extend_beat_times(beat_times, int(ends[-1]))
        mid = (t[starts] + t[ends]) / 2
        steps = [int(i) for i in np.flatnonzero((mid >= box[0]) & (mid <= box[1]))]
        beats = []
        if not steps:
            return
    if steps and (box is not None or not beats):
        lo, hi = steps[0], steps[-1]
        ss["run_from"], ss["run_to"] = lo, hi
        ss["move_to"] = min(len(specs), hi + 1) if lo > 0 else len(specs)
        ss["at_beat"] = int(starts[lo])
        ss["_figure_note"] = f"selected step {lo}" if lo == hi else f"selected steps {lo}-{hi}"
    elif beats:
        b = beats[0]
        cau = ss.get("palette_cau")
        if ss.get("click_places") and cau:
            n = 1 if cau == "NIL" else int(ss.get("step_beats", 1))
            ss["_figure_note"] = f"clicked dance beat {b}"
            session.do(ds, cid, Place(str(cau), n, b), ctx, autosave)
        else:
            ss["at_beat"] = b
            ss["_figure_note"] = f"beat cursor at dance beat {b}"


def audio(tr: pd.Series, start_s: float, key: str) -> None:
    ds = state.dataset()
    if not isinstance(tr["sha256"], str) or not ds.resolve(str(tr["path"])).exists():
        st.caption("no audio file for this track")
        return
    data, fmt = state.player_audio(str(ds.root), str(tr["path"]), str(tr["sha256"]))
    st.audio(data, format=fmt, start_time=float(max(0.0, start_s)))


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


def clip_figure(ds, t: dict, cau: str):
    from choreo.annotator.preview import clip_joints
    from choreo.dataset.mocap.clips import clip_for
    from choreo.dataset.mocap.plot import animation_figure

    clip = clip_for(t["clips"], t["c3d_files"], cau)
    if clip is None:
        return None, "no clip with a stored C3D file"
    pts, joints, bones, fps = clip_joints(ds, clip)
    fig = animation_figure(
        pts,
        joints,
        fps,
        bones=bones,
        first_frame=float(clip["start_frame"]),
        max_frames=60,
        title=f"{cau}: {clip['clip_id']}",
    )
    fig.update_layout(height=380, margin=dict(l=0, r=0, t=40, b=0))
    fit_3d(fig)
    return (
        fig,
        f"clip {clip['clip_id']}: frames {clip['start_frame']:g}-{clip['end_frame']:g} of {clip['c3d_id']}, "
        f"{'' if pd.isna(clip['n_beats']) else int(clip['n_beats'])} beats",
    )


def dance_caption(row, e: session.Edit, place, grid, grid_note: str) -> str:
    specs = e.history.present
    rev = int(row["revision"])
    return (
        f"{row['choreography_id']} - revision {rev} by {row['annotator']} ({row['status']})"
        + (f", editing from revision {e.base_revision}" if e.base_revision != rev else "")
        + f" - {len(specs)} steps, {budget_of(specs)} beats"
        + (
            f" - dance beat 0 = grid beat {place.offset_beat} at {grid.times_s[place.offset_beat]:.2f} s ({place.how})"
            if place
            else ""
        )
        + (f" - {grid_note}" if grid_note else "")
    )


@st.fragment
def edit_fragment(
    ds,
    t,
    tr,
    row,
    cid: str,
    ctx: session.SaveContext,
    grid,
    place,
    beat_times,
    duration_s,
    autosave: bool,
    grid_note: str,
) -> None:
    """The Edit view as a fragment: a click on its buttons or figure reruns only this part.

    The page above it (track, dance, caption of the revision, conflict box, sidebar)
    reruns only when an edit wrote to the dataset or met a conflict, or a burst went
    idle: then the whole page runs again, so it never shows an old revision.
    """
    ss = st.session_state
    if (
        ss.pop(session.PAGE_STALE, False)
        or session.end_bursts(ds, idle_only=True)
        or dance_list_stale(str(tr["track_id"]))
    ):
        st.rerun(scope="app")
    e: session.Edit = ss[session.key(cid)]
    if grid is not None and place is not None:  # the steps may have changed since the page ran: their beats with them
        beat_times = dance_beat_times(grid.times_s, place.offset_beat, budget_of(e.history.present))
    if cid in session.unsaved():  # the sidebar's marker is drawn by the page: this one follows the fragment's edits
        st.html('<div class="choreo-unsaved" style="display:none"></div>')
    edit_view(ds, t, tr, row, e, ctx, grid, place, beat_times, duration_s, autosave, grid_note)


DANCES_LISTED = "_dances_listed"  # {"track", "ids", "revision"}: what the page's Dance selector offers, as of when


def list_dances(track_id: str, ids: list[str], revision: int) -> None:
    """Record the dances the page offers on ``track_id``, read from the dataset at ``revision``."""
    st.session_state[DANCES_LISTED] = {"track": track_id, "ids": sorted(ids), "revision": revision}


def dance_list_stale(track_id: str) -> bool:
    """Someone else created a dance on this track since the page listed them.

    A click in the Edit view reruns only its fragment, so the Dance selector above it would not
    offer the new dance until the page next runs in full. Only the list is compared: another
    person's revisions of a listed dance leave it alone (they are met, if at all, by the
    conflict check when this person saves).
    """
    listed = st.session_state.get(DANCES_LISTED)
    if not listed or listed["track"] != track_id:
        return False
    rev = state.revision()
    if rev == listed["revision"]:
        return False
    if state.dances_on(track_id) == listed["ids"]:
        listed["revision"] = rev  # the dataset changed elsewhere: no need to look again until it changes more
        return False
    return True


def edit_figure(tr, row, specs, grid, place, duration_s) -> PlainFigure:
    """The Edit view's figure as the session shows it: its x axis, the beat cursor, a model draft."""
    draft = st.session_state.get(session.draft_key(row["choreography_id"]))
    return figure(
        tr,
        row,
        specs,
        grid,
        place,
        duration_s,
        axis=st.session_state.get("x_axis", "seconds"),
        cursor_beat=st.session_state.get("at_beat"),
        draft=draft["steps"] if draft else None,
    )


def edit_music(tr, row, specs, grid, place, duration_s) -> None:
    """The Edit view's music chart, drawn by the page above the fragment (:func:`show_music`)."""
    show_music(edit_figure(tr, row, specs, grid, place, duration_s), "track_figure")


def _axis_changed() -> None:
    # the music chart is drawn outside the fragment: a new x axis reruns the page, so it follows
    st.session_state[session.PAGE_STALE] = True


KEPT = "_kept_widgets"  # {widget key: (scope, value)}: not a widget's key, so it outlives a page change
EDIT_DRAWN = "_edit_drawn"  # the Edit view's widgets were drawn by the last run (page or fragment)
EDIT_REDRAWN = "_edit_redrawn"  # this run draws them after a run that did not


def page_run_starts() -> None:
    """Before every page runs (the app calls it): note whether the run before this one drew the Edit view, and keep
    the kept widgets' values as the browser sent them.

    A change whose own run was cut short (the x axis reruns the page; the person
    clicks Library before that run reached the widget) is in the session state
    now, and would be gone once this run, on another page, forgets the widget.
    """
    ss = st.session_state
    ss[EDIT_REDRAWN] = not ss.pop(EDIT_DRAWN, False)
    kept = ss.get(KEPT, {})
    for key, (scope, _) in kept.items():
        if key in ss:
            kept[key] = (scope, ss[key])


def edit_view_drawn() -> None:
    """The Edit view's widgets are drawn: a fragment's rerun after this one sends none of their values again."""
    st.session_state[EDIT_DRAWN], st.session_state[EDIT_REDRAWN] = True, False


def restore(key: str, default, scope=None, valid=lambda v: True) -> None:
    """Give the widget ``key`` a value before it is drawn, when Streamlit has none for it: the one it showed last
    (:func:`remember`) if that was in the same ``scope`` (the dance, the CAU) and is ``valid`` now, else ``default``.

    Streamlit forgets a page's widgets while another page runs, and the Edit view
    is left out while another view is shown: back on it, each field would read its
    default (the CAU's beats 1, the palette its first CAU, the run steps 0), and the
    next edit would go somewhere the person did not leave it. A run that ends early
    (``st.stop``, ``st.rerun``; the new-dance form used to stop) forgets nothing, yet
    the browser drew none of these widgets: it draws them again from their defaults
    while the server keeps their values (the field reads 1 beat, the CAU placed has 8),
    so on the first run that draws them again each value is sent to the browser anew.
    """
    ss = st.session_state
    if key in ss:
        if ss.get(EDIT_REDRAWN):
            ss[key] = ss[key]  # set through the Session State API: the widget's value goes to the browser
        return
    kept = ss.get(KEPT, {}).get(key)
    ss[key] = kept[1] if kept is not None and kept[0] == scope and valid(kept[1]) else default


def remember(key: str, value, scope=None):
    """Keep what the widget ``key`` shows now, for :func:`restore`; returns ``value``."""
    st.session_state.setdefault(KEPT, {})[key] = (scope, value)
    return value


def edit_view(
    ds,
    t,
    tr,
    row,
    e: session.Edit,
    ctx: session.SaveContext,
    grid,
    place,
    beat_times,
    duration_s,
    autosave: bool,
    grid_note: str = "",
) -> None:
    cid = e.choreography_id
    specs = e.history.present
    lib = editing.Library.from_tables(t["caus"], t["clips"], t["c3d_files"])
    warnings = editing.check_sequence(
        specs, str(tr["dance_type"]), lib, beat_times_s=beat_times, audio_duration_s=duration_s
    )
    fig = edit_figure(tr, row, specs, grid, place, duration_s)
    st.session_state["_figure_traces"] = fig.names
    show_figure(
        fig,
        "track_figure",
        with_music=False,
        on_select=lambda: on_figure(ds, cid, ctx, autosave, beat_times),
        selection_mode=("points", "box"),
    )
    st.caption(dance_caption(row, e, place, grid, grid_note))
    f1, f2 = st.columns([2, 3])
    remember(
        "x_axis",
        f1.radio("x axis", AXES, horizontal=True, key="x_axis", label_visibility="collapsed", on_change=_axis_changed),
    )
    f2.caption(
        "Click a beat mark to move the beat cursor (or place the CAU, with *click places* on); click a step to "
        "select it; drag a box over steps to select a run; scroll to zoom."
        + (f" Last: {st.session_state['_figure_note']}." if st.session_state.get("_figure_note") else "")
    )

    left, right = st.columns([2, 3])
    with left:
        st.markdown("**Palette**")
        pal = palette_of(str(ds.root), state.revision(), str(tr["dance_type"]))
        restore("cau_search", "")
        q = remember("cau_search", st.text_input("Search CAUs", key="cau_search", placeholder="e.g. W-3 or 6 beats"))
        q = q.strip().lower()
        if q and not pal.empty:
            pal = pal[[q in f"{r.cau} {r.beats} beats".lower() for r in pal.itertuples()]]
        if pal.empty:
            st.info("No CAU of this dance type matches.")
            cau, n = None, 1
        else:
            info = {
                r.cau: f"{r.cau} - {r.beats} beats"
                + (f" - {r.clips} clip" + ("s" if r.clips != 1 else "") if r.kind == "motion" else f" - {r.kind}")
                for r in pal.itertuples()
            }
            dance_type = str(tr["dance_type"])
            restore("palette_cau", pal["cau"].iloc[0], dance_type, valid=lambda c: c in info)
            cau = st.selectbox("CAU", list(pal["cau"]), key="palette_cau", format_func=lambda c: info.get(c, c))
            remember("palette_cau", cau, dance_type)
            nominal = int(pal.set_index("cau").loc[cau, "beats"])
            if st.session_state.get("_beats_for") != cau:  # another CAU: its own number of beats
                st.session_state["step_beats"] = nominal
                st.session_state["_beats_for"] = cau
            restore("step_beats", nominal, cau)  # (not 1, the field's least, after a page change)
            n = remember("step_beats", st.number_input("Beats", 1, 64, key="step_beats", disabled=cau == "NIL"), cau)
            if cau == "NIL":
                n = 1
            restore("click_places", False)
            remember(
                "click_places",
                st.toggle(
                    "Click places it", key="click_places", help="A click on a beat of the figure places this CAU there"
                ),
            )
            recent = [c for c in st.session_state.get("_recent_caus", []) if c in set(pal["cau"])][:5]
            if recent:
                rc = st.columns(len(recent))
                for i, c in enumerate(recent):
                    rc[i].button(
                        c,
                        key=f"recent_{i}",
                        help=f"key {i + 1}",
                        width="stretch",
                        on_click=lambda c=c: st.session_state.__setitem__("palette_cau", c),
                    )
            restore("clip_preview", False)
            if remember("clip_preview", st.toggle("3D preview of its clip", key="clip_preview")):
                try:
                    fig, note = clip_figure(ds, t, cau)
                except DatasetError as exc:
                    fig, note = None, str(exc)
                if fig is None:
                    st.caption(note)
                else:
                    st.plotly_chart(fig, width="stretch", key="clip_fig")
                    st.caption(note)
    with right:
        from choreo.annotator.player import KEYS_JS, SHORTCUTS

        h1, h2 = st.columns([3, 1])
        h1.markdown("**Edit**")
        with h2.popover("Keys", width="stretch"):
            st.markdown("\n".join(f"- **{k}**: {what}" for k, what in SHORTCUTS))
        st.html(KEYS_JS, unsafe_allow_javascript=True)
        can = bool(ctx.annotator) and e.conflict is None
        a1, a2 = st.columns(2)
        if st.session_state.get("_at_beat_for") != cid:  # a dance opens with the cursor at its end
            st.session_state["at_beat"] = budget_of(specs)
            st.session_state["_at_beat_for"] = cid
        restore("at_beat", budget_of(specs), cid)  # not beat 0: the next placement would go to the dance's start
        at = a1.number_input(
            "At dance beat",
            0,
            100000,
            key="at_beat",
            help="Where the CAU goes; snaps to the step there. Moves on after each placement.",
        )
        remember("at_beat", int(at), cid)
        a2.write("")
        a2.button(
            f"Place {cau or ''} at beat {at}",
            key="btn_place",
            type="primary",
            disabled=not can or cau is None,
            width="stretch",
            on_click=session.do,
            args=(ds, cid, Place(cau or "", int(n), int(at)), ctx, autosave),
        )
        n_steps = len(specs)
        b1, b2, b3 = st.columns(3)
        last = max(n_steps - 1, 0)
        restore("run_from", 0, cid, valid=lambda v: 0 <= v <= last)
        restore("run_to", 0, cid, valid=lambda v: 0 <= v <= last)
        restore("move_to", n_steps, cid, valid=lambda v: 0 <= v <= n_steps)
        lo = remember("run_from", b1.number_input("Steps from", 0, last, key="run_from"), cid)
        hi = remember("run_to", b2.number_input("to (incl.)", 0, last, key="run_to"), cid)
        to = remember("move_to", b3.number_input("Move before step", 0, n_steps, key="move_to"), cid)
        lo, hi = int(min(lo, hi)), int(max(lo, hi)) + 1
        has_run = can and n_steps > 0
        r1 = st.columns(4)
        r1[0].button(
            "Insert before",
            key="btn_insert",
            disabled=not can or cau is None,
            width="stretch",
            on_click=session.do,
            args=(ds, cid, Insert(lo, cau or "", int(n)), ctx, autosave),
        )
        r1[1].button(
            "Replace",
            key="btn_replace",
            disabled=not has_run or cau is None,
            width="stretch",
            on_click=session.do,
            args=(ds, cid, Replace(lo, hi, cau or "", int(n)), ctx, autosave),
        )
        r1[2].button(
            "Delete",
            key="btn_delete",
            disabled=not has_run,
            width="stretch",
            on_click=session.do,
            args=(ds, cid, Delete(lo, hi), ctx, autosave),
        )
        r1[3].button(
            "Duplicate",
            key="btn_duplicate",
            disabled=not has_run,
            width="stretch",
            on_click=session.do,
            args=(ds, cid, Duplicate(lo, hi), ctx, autosave),
        )
        r2 = st.columns(4)
        r2[0].button(
            "Move",
            key="btn_move",
            disabled=not has_run,
            width="stretch",
            on_click=session.do,
            args=(ds, cid, Move(lo, hi, int(to)), ctx, autosave),
        )
        r2[1].button(
            "Insert NIL",
            key="btn_nil",
            disabled=not can,
            width="stretch",
            help="Wait one beat before the first selected step",
            on_click=session.do,
            args=(ds, cid, InsertNil(lo if n_steps else 0), ctx, autosave),
        )
        r2[2].button(
            "Undo",
            key="btn_undo",
            disabled=not (can and e.history.can_undo),
            width="stretch",
            help=e.history.undo_label,
            on_click=session.undo,
            args=(ds, cid, ctx, autosave),
        )
        r2[3].button(
            "Redo",
            key="btn_redo",
            disabled=not (can and e.history.can_redo),
            width="stretch",
            help=e.history.redo_label,
            on_click=session.undo,
            args=(ds, cid, ctx, autosave, True),
        )
        if not autosave:
            st.button(
                "Save draft" + (" (unsaved changes)" if e.history.dirty else ""),
                key="btn_save",
                disabled=not (can and e.history.dirty),
                on_click=lambda: session.save(
                    ds, e, ctx, "saved: " + editing.diff_text(e.history.saved, e.history.present)
                ),
            )
        elif e.working is not None:  # ends the burst now instead of at the next pause
            st.button(
                f"Save now ({len(e.working.edits)} edit{'s' if len(e.working.edits) != 1 else ''} kept)",
                key="btn_save",
                disabled=not can,
                on_click=session.end_burst,
                args=(ds, cid),
            )
        if e.pending is not None:
            p = e.pending
            what = editing.describe(p.arg) if p.action == "do" else ("redo" if p.arg else "undo")
            st.warning(f'{p.question} Go ahead with "{what}"?', icon="✋")
            y, n_ = st.columns(2)
            y.button(
                "Yes, edit this dance" if p.for_dance else "Yes, add the waits",
                key="consent_yes",
                type="primary",
                width="stretch",
                on_click=session.answer,
                args=(ds, cid, ctx, autosave, True),
            )
            n_.button(
                "Cancel",
                key="consent_no",
                width="stretch",
                on_click=session.answer,
                args=(ds, cid, ctx, autosave, False),
            )
        elif ctx.ask and not e.consent:
            st.caption(f"✋ {ctx.ask} You will be asked before the first edit.")
        for msg in e.errors:
            st.error(msg)
        if e.last_message:
            kept = e.working is not None and e.working.specs == e.history.present
            st.caption(
                ("✅ " if not e.history.dirty else "" if kept else "✏️ ")
                + e.last_message
                + ("" if not e.history.dirty or kept else " - not saved yet")
            )
        if not ctx.annotator:
            st.info("Enter your name in the sidebar to edit.")

    st.markdown(f"**Steps** - {len(specs)} steps, {budget_of(specs)} beats")
    if warnings:
        # One line, the list behind it: a dance full of CAUs without mocap must not push the steps off the screen.
        counts: dict[str, int] = {}
        for w in warnings:
            counts[w.code] = counts.get(w.code, 0) + 1
        words = {
            "no_mocap": "without motion capture",
            "beyond_audio": "beyond the audio",
            "wrong_type": "of another dance type",
            "unknown_cau": "not in the library",
            "clip_beats": "with beats unlike their clip's",
            "cau_beats": "with beats unlike the library's",
        }
        line = "; ".join(
            f"{n} step{'s' if n != 1 else ''} {words.get(c, c)}" if c != "beyond_audio" else words[c]
            for c, n in counts.items()
        )
        with st.expander(f"⚠️ {len(warnings)} warning{'s' if len(warnings) != 1 else ''}: {line}", expanded=False):
            for w in warnings:
                st.markdown(f"- {w.message}")
    st.html(steps_table_html(_steps_frame(specs, beat_times, warnings)))
    if beat_times is not None:
        opts = ["dance start"] + [f"step {i}: {s.cau}" for i, s in enumerate(specs)] + ["a beat", "the beat cursor"]
        p1, p2, p3 = st.columns([2, 1, 1])
        restore("play_from", opts[0], cid, valid=lambda v: v in opts)
        pick = remember("play_from", p1.selectbox("Play from", opts, key="play_from"), cid)
        bt = extend_beat_times(beat_times, max(budget_of(specs), int(st.session_state.get("at_beat", 0))))
        if pick == "a beat":
            restore("play_beat", 0, cid, valid=lambda v: 0 <= v <= budget_of(specs))
            b = remember("play_beat", p2.number_input("dance beat", 0, budget_of(specs), key="play_beat"), cid)
            start = float(bt[int(b)])
        elif pick == "the beat cursor":
            start = float(bt[int(st.session_state.get("at_beat", 0))])
        elif pick == "dance start":
            start = float(beat_times[0])
        else:
            k = int(pick.split(":")[0].split()[1])
            start = float(beat_times[int(editing.step_start_beats([s.n_beats for s in specs])[k])])
        restore("metronome", False)
        click = remember(
            "metronome",
            p3.toggle(
                "Click on the beats",
                key="metronome",
                help="A click on every grid beat while it plays, higher on downbeats",
            ),
        )
        audio(tr, start, "play")
        if grid is not None:
            from choreo.annotator.player import player_html

            st.iframe(player_html(start, grid.times_s, grid.beat_in_bar == 1, click), height=22)
    edit_view_drawn()
    if grid is not None and place is not None:
        model_draft_panel(ds, tr, e, ctx, grid, place, beat_times, autosave)
    if specs:
        c1, c2 = st.columns([1, 3])
        if c1.button(
            "Submit for review",
            key="btn_submit",
            disabled=not (ctx.annotator and e.conflict is None) or row["status"] == "submitted" and not e.history.dirty,
        ):
            try:
                new = annotation.submit(
                    ds,
                    e.choreography_id,
                    e.base_revision,
                    specs,
                    ctx.annotator,
                    grid_times_s=ctx.grid_times_s,
                    offset_beat=ctx.offset_beat,
                )
            except ConflictError as exc:
                session.record_conflict(ds, e, exc)
                st.rerun()
            except DatasetError as exc:
                st.error(str(exc))
            else:
                session.submitted(ds, e, new)
                st.rerun()


def find_runs() -> list[Path]:
    """Trained CAU runs (directories with a run.json) under $CHOREO_RUNS, default ./runs; the variable may name one
    run. Motion runs there are the Preview's (:func:`choreo.annotator.motion_preview.find_motion_runs`)."""
    from choreo.baselines.motion.io import is_motion_run

    root = Path(os.environ.get("CHOREO_RUNS", "runs"))
    found = [root] if (root / "run.json").is_file() else []
    if root.is_dir():
        # not hidden folders: a run being written, or the old one of a run replaced, lives beside it as .NAME.*
        found += sorted(p.parent for p in root.glob("*/run.json") if not p.parent.name.startswith("."))
    return [p for p in found if not is_motion_run(p)]


def _ask_model(
    cid: str, run_dir: str, track_id: str, dance_type: str, start_s: float, end_s: float, offset: int
) -> None:
    from choreo.baselines.cau.data import track_music
    from choreo.baselines.cau.predict import predict_music
    from choreo.baselines.cau.train import load_run

    ss = st.session_state
    ss.pop(f"model_error:{cid}", None)
    try:
        run = load_run(Path(run_dir))
        tm = track_music(state.dataset(), track_id)
        gen, settings = predict_music(run, tm, dance_type, start_s=start_s, end_s=end_s, run_name=run_dir)
    except (DatasetError, OSError, ValueError) as exc:
        ss[f"model_error:{cid}"] = str(exc)
        return
    # Waits need no placing (a step past the end brings its own); steps before the dance's start cannot go in.
    steps = [
        (str(tok), int(gb) - offset, int(n)) for tok, gb, n, _ in gen.steps(tm) if tok not in ("NIL", "SOD", "EOD")
    ]
    ss[session.draft_key(cid)] = {"settings": settings, "steps": [x for x in steps if x[1] >= 0]}


def _take_draft(ds, cid: str, ctx: session.SaveContext, autosave: bool, how: str) -> None:
    ss = st.session_state
    d = ss.get(session.draft_key(cid))
    if not d or not d["steps"]:
        return
    take = d["steps"] if how == "all" else d["steps"][:1]
    ops = tuple(Place(c, n, b) for c, b, n in take)
    what = (
        f"{len(take)} steps of the model draft"
        if how == "all"
        else f"model draft step {take[0][0]} at beat {take[0][1]}"
    )
    session.accept_draft(ds, cid, ctx, autosave, ops, f"accepted {what} ({d['settings']})")


def model_draft_panel(
    ds, tr, e: session.Edit, ctx: session.SaveContext, grid, place, beat_times, autosave: bool
) -> None:
    """Ask a trained run for a draft of a span, see it in the figure, take it step by step or all at once."""
    cid = e.choreography_id
    with st.expander("Model draft", expanded=bool(st.session_state.get(session.draft_key(cid)))):
        runs = find_runs()
        if not runs:
            st.info(
                f"No trained run found under {os.environ.get('CHOREO_RUNS', 'runs')} (set CHOREO_RUNS to the folder "
                "of your runs). "
                f"Train one with `choreo train cau {state.dataset().root} --model choreonet -o runs/choreonet` "
                "(`--model ngram` trains in seconds)."
            )
            return
        m1, m2, m3 = st.columns([2, 1, 1])
        names = [str(r) for r in runs]
        restore("model_run", names[0], valid=lambda v: v in names)  # the run is the person's, whatever the dance
        run = remember("model_run", m1.selectbox("Run", names, key="model_run"))
        n_beats = sum(s.n_beats for s in e.history.present)
        restore("model_from", int(st.session_state.get("at_beat", 0)), cid, valid=lambda v: 0 <= v <= 100000)
        lo = remember("model_from", m2.number_input("from dance beat", 0, 100000, key="model_from"), cid)
        restore("model_to", int(max(lo + 16, n_beats)), cid, valid=lambda v: 1 <= v <= 100000)
        hi = remember("model_to", m3.number_input("to dance beat", 1, 100000, key="model_to"), cid)
        bt = extend_beat_times(beat_times, int(max(hi, lo) + 1))
        st.button(
            "Ask the model for a draft of this span",
            key="model_ask",
            disabled=hi <= lo,
            on_click=_ask_model,
            args=(
                cid,
                run,
                str(tr["track_id"]),
                str(tr["dance_type"]),
                float(bt[int(lo)]),
                float(bt[int(hi)]),
                place.offset_beat,
            ),
        )
        if st.session_state.get(f"model_error:{cid}"):
            st.error(st.session_state[f"model_error:{cid}"])
        d = st.session_state.get(session.draft_key(cid))
        if d:
            st.caption(
                f"Draft ({d['settings']}), shown in the figure's draft lane: "
                + ", ".join(f"{c} at beat {b} ({n})" for c, b, n in d["steps"][:12])
                + (" ..." if len(d["steps"]) > 12 else "")
            )
            a1, a2, a3 = st.columns(3)
            can = bool(ctx.annotator) and e.conflict is None and bool(d["steps"])
            a1.button(
                "Accept the next step",
                key="model_next",
                disabled=not can,
                on_click=_take_draft,
                args=(ds, cid, ctx, autosave, "next"),
            )
            a2.button(
                "Accept all",
                key="model_all",
                type="primary",
                disabled=not can,
                on_click=_take_draft,
                args=(ds, cid, ctx, autosave, "all"),
            )
            a3.button(
                "Discard the draft",
                key="model_discard",
                on_click=lambda: st.session_state.pop(session.draft_key(cid), None),
            )


def budget_of(specs) -> int:
    return int(sum(s.n_beats for s in specs))


def conflict_box(ds, e: session.Edit, ctx: session.SaveContext) -> None:
    c = e.conflict
    st.error(f"Not saved: {c.message}")
    mine, theirs = e.history.present, c.their_specs
    m1, m2 = st.columns(2)
    m1.markdown(f"**Yours** ({len(mine)} steps, unsaved)")
    m1.code(" ".join(s.cau for s in mine) or "(empty)", language=None)
    m2.markdown(f"**Revision {c.their_revision} by {c.their_annotator}** ({len(theirs)} steps)")
    m2.code(" ".join(s.cau for s in theirs) or "(empty)", language=None)
    st.caption(
        "From theirs to yours: " + editing.diff_text(theirs, mine, limit=5)
        if theirs != mine
        else "Your steps and theirs are the same; any way out keeps them once."
    )
    b = st.columns(3)
    b[0].button(
        "Merge: replay my edits onto theirs",
        key="merge",
        type="primary",
        on_click=session.resolve,
        args=(ds, e.choreography_id, "merge", ctx),
    )
    b[1].button(
        "Keep mine (theirs stays in the history)",
        key="keep_mine",
        on_click=session.resolve,
        args=(ds, e.choreography_id, "mine", ctx),
    )
    b[2].button(
        "Take theirs (drop my unsaved edits)",
        key="take_theirs",
        on_click=session.resolve,
        args=(ds, e.choreography_id, "theirs", ctx),
    )


def grid_view(ds, tr, row, e: session.Edit, tg, place) -> None:
    from choreo.dataset.music import grid as g
    from choreo.dataset.music.extract import ACT_FPS
    from choreo.dataset.music.pipeline import save_corrected_grid

    track_id = str(tr["track_id"])
    if tg is None:
        st.info("This track has no beat grid to correct yet: extract its features on the Tracks page.")
        return
    ck = f"grid_candidate:{track_id}"
    cand = st.session_state.get(ck, tg.grid)
    st.caption(
        f"Editing the {tg.which} grid: {len(tg.grid)} beats at {tg.grid.tempo_bpm():.1f} bpm. "
        f"Candidate: {len(cand)} beats at {cand.tempo_bpm():.1f} bpm"
        + (" (unchanged)" if cand.equals(tg.grid) else " (not saved)")
    )
    c = st.columns(4)
    op = c[0].selectbox(
        "Correction",
        ["halve", "double", "shift bars", "shift phase", "insert beat", "delete beat", "retrack region"],
        key="grid_op",
    )
    args: dict = {}
    if op == "halve":
        args["keep"] = c[1].selectbox("keep beat", [0, 1], key="g_keep")
    elif op == "shift bars":
        args["k"] = c[1].number_input("beats", -8, 8, 1, key="g_k")
    elif op == "shift phase":
        args["fraction"] = c[1].number_input("fraction of a beat", -0.95, 0.95, 0.5, 0.05, key="g_frac")
    elif op == "insert beat":
        args["time_s"] = c[1].number_input(
            "at time [s]", 0.0, float(cand.times_s[-1]) + 10, float(cand.times_s[0]), 0.01, key="g_t"
        )
    elif op == "delete beat":
        args["index"] = c[1].number_input("beat index", 0, len(cand) - 1, 0, key="g_i")
    elif op == "retrack region":
        args["start_s"] = c[1].number_input("from [s]", 0.0, float(cand.times_s[-1]), 0.0, key="g_a")
        args["end_s"] = c[2].number_input(
            "to [s]", 0.0, float(cand.times_s[-1]) + 10, float(cand.times_s[-1]), key="g_b"
        )
        bpm = cand.tempo_bpm()
        args["min_bpm"], args["max_bpm"] = c[3].slider(
            "tempo range [bpm]", 30.0, 260.0, (round(bpm * 0.8), round(bpm * 1.2)), key="g_bpm"
        )
    b = st.columns(4)
    if b[0].button("Apply to candidate", key="grid_apply"):
        try:
            if op == "halve":
                cand = g.halve(cand, int(args["keep"]))
            elif op == "double":
                cand = g.double(cand)
            elif op == "shift bars":
                cand = g.shift_bars(cand, int(args["k"]))
            elif op == "shift phase":
                cand = g.shift_phase(cand, float(args["fraction"]))
            elif op == "insert beat":
                cand = g.insert_beat(cand, float(args["time_s"]))
            elif op == "delete beat":
                cand = g.delete_beat(cand, int(args["index"]))
            else:
                act = state.activations(str(ds.root), state.features_version(), track_id)
                if act is None:
                    raise ValueError("re-tracking needs the track's activations; extract features first")
                cand = g.retrack_region(
                    cand,
                    act.beat,
                    ACT_FPS,
                    float(args["start_s"]),
                    float(args["end_s"]),
                    *map(float, (args["min_bpm"], args["max_bpm"])),
                )
            st.session_state.setdefault(
                f"{ck}:base", tg.grid
            )  # what the candidate was built on, for the save's conflict check
            st.session_state[ck] = cand
            st.rerun()
        except ValueError as exc:
            st.error(str(exc))
    if b[1].button(
        "Save as corrected grid",
        key="grid_save",
        type="primary",
        disabled=cand.equals(tg.grid) or not state.annotator(),
    ):
        try:
            save_corrected_grid(ds, track_id, cand, expected=st.session_state.get(f"{ck}:base", tg.grid))
        except DatasetError as exc:
            st.error(str(exc))
        else:
            st.session_state.pop(ck, None)
            st.session_state.pop(f"{ck}:base", None)
            st.success("Saved the corrected grid; the detected grid is kept beside it.")
            st.rerun()
    if b[2].button("Discard candidate", key="grid_discard", disabled=cand.equals(tg.grid)):
        st.session_state.pop(ck, None)
        st.session_state.pop(f"{ck}:base", None)
        st.rerun()
    if tg.which == "corrected" and b[3].button("Reset to detected grid", key="grid_reset"):
        save_corrected_grid(ds, track_id, None)
        st.rerun()
    cplace = placement(row, cand.times_s)
    show_figure(
        figure(
            tr, row, e.history.present, cand, cplace, float(tr["duration_s"]) if pd.notna(tr["duration_s"]) else None
        ),
        "grid_figure",
    )


@st.cache_data(show_spinner="Filling the transitions with the motion run...", max_entries=8)
def _learned_preview(root: str, revision: int, steps: tuple, beat_times: tuple, run_path: str, mtime_ns: int):
    """The motion stage's preview, cached per dataset revision, steps, grid and version of the run's files."""
    from choreo.annotator.motion_preview import learned_preview
    from choreo.dataset.choreography import StepSpec
    from choreo.dataset.store import Dataset

    run = state.motion_run(run_path)
    specs = [StepSpec(c, n) for c, n in steps]
    return learned_preview(Dataset.open(root), specs, np.asarray(beat_times, dtype=np.float64), run)


def preview_transitions() -> tuple[str, bool]:
    """The Preview's motion run (a folder; default the first found under $CHOREO_RUNS) and whether to use it."""
    from choreo.annotator.motion_preview import find_motion_runs, runs_folder

    ss = st.session_state
    if "_preview_run" not in ss:  # the tab's choice: the widgets' own state goes when another view is shown
        found = find_motion_runs()
        ss["_preview_run"], ss["_preview_learned"] = (str(found[0]) if found else ""), True
    c1, c2 = st.columns([3, 1])
    run = c1.text_input(
        "Motion run",
        key="preview_motion_run",
        **({} if "preview_motion_run" in ss else {"value": ss["_preview_run"]}),
        placeholder=f"a folder written by choreo motion train (none found under {runs_folder()})",
        help="The transitions model that fills each junction (`choreo motion train DS -o runs/inpaint`). The first "
        "motion run under $CHOREO_RUNS (default ./runs) is chosen by itself; empty: the 0.2 s linear blend.",
    ).strip()
    learned = c2.toggle(
        "Learned transitions",
        key="preview_learned",
        disabled=not run,
        help="Off: the same dance joined with the 0.2 s linear blend, to compare",
        **({} if "preview_learned" in ss else {"value": ss["_preview_learned"]}),
    )
    ss["_preview_run"], ss["_preview_learned"] = run, bool(learned)
    return run, bool(run) and learned


def _preview_figure(points: np.ndarray, joints: tuple, bones: list, fps: float, title: str) -> go.Figure:
    from choreo.dataset.mocap.plot import animation_figure

    pts = np.asarray(points, dtype=float)
    flat = pts[np.isfinite(pts).all(axis=2)]
    travel_mm = float(np.max(flat[:, :2].max(axis=0) - flat[:, :2].min(axis=0))) if len(flat) else 0.0
    # A dance that crosses the room: the camera follows the dancer, or the whole path would leave them tiny.
    follow = FOLLOW_WINDOW_MM if travel_mm > 1.5 * FOLLOW_WINDOW_MM else None
    fig = animation_figure(points, joints, fps, bones=bones, max_frames=400, title=title, follow_mm=follow)
    fig.update_layout(height=560)
    fit_3d(fig)
    if follow:  # the followed window is a wide, low box: from further back its floor corners stay in view
        fig.update_layout(scene_camera_eye=dict(x=1.5, y=1.5, z=0.45))
    return fig


FOLLOW_WINDOW_MM = 3000.0  # the floor a followed dancer is shown on: arms spread and a step each way


@st.cache_data(show_spinner="Drawing the dance...", max_entries=4)
def _preview_page(
    points: np.ndarray, joints: tuple, bones: list, fps: float, title: str, audio: tuple[str, str, str], start_s: float
) -> str:
    """The synced player's page (figure and music, several MB), drawn once per dance and transitions, so toggling
    between the learned transitions and the blend, or coming back to the view, sends it without drawing it again.
    ``audio`` is (dataset root, track path, sha256): the content is part of the key."""
    from choreo.annotator.synced import synced_player_html
    from choreo.dataset.store import Dataset

    root, path, _ = audio
    ds = Dataset.open(root)
    mime = {".mp3": "audio/mpeg", ".wav": "audio/wav", ".flac": "audio/flac", ".ogg": "audio/ogg"}.get(
        ds.resolve(path).suffix.lower(), "audio/mpeg"
    )
    fig = _preview_figure(points, joints, bones, fps, title)
    return synced_player_html(fig, ds.read_bytes(path), mime, start_s, fps)


def preview_view(ds, t, tr, row, e: session.Edit, beat_times) -> None:
    from choreo.annotator.preview import dance_segments
    from choreo.dataset.mocap.assemble import BLEND_S, assemble

    specs = e.history.present
    if beat_times is None or not specs:
        st.info("Nothing to preview: the dance needs steps and a beat grid.")
        return
    run_path, learned = preview_transitions()
    lp = None
    if learned:
        try:
            lp = _learned_preview(
                str(ds.root),
                ds.manifest().revision,
                tuple((s.cau, int(s.n_beats)) for s in specs),
                tuple(float(b) for b in beat_times),
                str(Path(run_path).resolve()),
                state.run_mtime_ns(run_path),
            )
        except (DatasetError, ValueError, OSError, RuntimeError) as exc:  # MotionError is a DatasetError
            why = str(exc)
            for named in (str(Path(run_path).resolve()), run_path):  # the loader's messages open with the folder
                why = why.removeprefix(f"{named}: ")
            st.warning(f"Motion run {run_path}: {why}. The preview shows the {BLEND_S:.1f} s linear blend instead.")
    if lp is not None:
        points, joints, bones, fps, held = lp.points_mm, lp.joints, lp.bones, lp.frame_rate_hz, list(lp.held)
        how = (
            "Clips time-warped to their beats on the grid, the root continued from clip to clip, and the "
            f"{lp.n_junctions} junctions filled by the learned transitions of {run_path}; "
        )
    else:
        try:
            segs, joints, bones = dance_segments(ds, specs, beat_times, t)
            a = assemble(segs)
        except (ValueError, DatasetError) as exc:
            st.info(f"No preview: {exc}")
            return
        points, fps = a.points, a.frame_rate_hz
        held = [s.label for s in segs if s.points is None and s.label not in ("NIL", "HOLD", "START")]
        how = f"Clips fitted to their beats on the grid, joined with a {BLEND_S:.1f} s linear blend at each junction; "
    st.caption(how + "the music's player drives the dance: play, pause or seek it and the skeleton follows.")
    if not run_path:
        st.caption(
            "Learned transitions: train a motion run (`choreo motion train DS -o runs/inpaint`) and give its folder "
            "above, or keep it under $CHOREO_RUNS (default ./runs) to have it chosen by itself."
        )
    title = f"{row['name']}: {len(specs)} steps, {points.shape[0] / fps:.1f} s"
    ds_audio = state.dataset()
    if isinstance(tr["sha256"], str) and ds_audio.resolve(str(tr["path"])).exists():
        audio = (str(ds_audio.root), str(tr["path"]), str(tr["sha256"]))
        st.iframe(_preview_page(points, joints, bones, fps, title, audio, float(beat_times[0])), height=720)
    else:
        st.caption("no audio file for this track: the animation plays on its own")
        st.plotly_chart(_preview_figure(points, joints, bones, fps, title), width="stretch", key="preview_fig")
    if held:
        st.caption(f"holding the pose for steps without a clip: {', '.join(sorted(set(held)))}")


def review_view(ds, t, row, e: session.Edit, ctx: session.SaveContext) -> None:
    cid = e.choreography_id
    hist = history_of(t["choreographies"], cid)
    cur = current_row(t["choreographies"], cid)
    st.markdown(
        f"**Status: {cur['status']}** (revision {int(cur['revision'])} by {cur['annotator']} at {cur['created_at']})"
    )
    if cur["status"] == "submitted":
        if not ctx.annotator:
            st.info("Enter your name in the sidebar to review.")
        elif annotation.same_person(ctx.annotator, str(cur["annotator"])):
            st.info(f"You submitted this revision; a reviewer other than {ctx.annotator} approves it or sends it back.")
        else:
            comment = st.text_input(
                "Reviewer's comment", key="review_comment", placeholder="what to change (needed to send back)"
            )
            r1, r2 = st.columns(2)
            for label, approve, col in (("Approve", True, r1), ("Send back to draft", False, r2)):
                if col.button(label, key=f"review_{approve}", type="primary" if approve else "secondary"):
                    try:
                        new = annotation.review(ds, cid, int(cur["revision"]), ctx.annotator, approve, comment)
                    except DatasetError as exc:
                        st.error(str(exc))
                    else:
                        e.base_revision = new
                        st.success(f"revision {new}: {'approved' if approve else 'sent back'}")
                        st.rerun()
    rows = []
    prev: tuple = ()
    for r in hist.itertuples():
        specs = editing.specs_from_steps(steps_of(t["steps"], cid, int(r.revision)))
        rows.append(
            {
                "revision": int(r.revision),
                "who": r.annotator,
                "when": r.created_at,
                "status": r.status,
                "comment": r.comment if isinstance(r.comment, str) else "",
                "steps": len(specs),
                "what changed": "first revision"
                if r.revision == hist["revision"].min()
                else editing.diff_text(prev, specs),
            }
        )
        prev = specs
    st.markdown("**Revision history**")
    st.dataframe(pd.DataFrame(rows[::-1]), hide_index=True, width="stretch", key="history_table")
    revs = [int(r["revision"]) for r in rows]
    pick = st.selectbox("Look at revision", revs[::-1], key="history_pick")
    old = editing.specs_from_steps(steps_of(t["steps"], cid, int(pick)))
    st.code(" ".join(s.cau for s in old) or "(no steps)", language=None)
    if pick != revs[-1]:
        st.caption(
            "Against the current revision: "
            + editing.diff_text(old, editing.specs_from_steps(steps_of(t["steps"], cid, revs[-1])), limit=6)
        )
        if st.button(
            f"Restore revision {pick}",
            key="restore",
            disabled=not ctx.annotator or e.history.dirty,
            help="Appends a copy of it as a new draft revision; nothing is deleted",
        ):
            try:
                end_s = annotation.end_time_s(ctx.grid_times_s, ctx.offset_beat, old)
                new = restore_revision(ds, cid, revs[-1], int(pick), ctx.annotator, end_s)
            except DatasetError as exc:
                st.error(str(exc))
            else:
                st.session_state.pop(session.key(cid), None)
                st.success(f"restored revision {pick} as revision {new}")
                st.rerun()


def agreement_view(t, track_id: str) -> None:
    rep = agreement(t, [track_id])
    if not rep.pairs:
        st.info("Only one annotator has choreographed this track; agreement needs dances by two.")
    else:
        st.metric("BLEU (this track)", f"{rep.corpus_bleu:.1f}")
        st.metric("Beats with the same CAU", f"{rep.beat_share:.0%}")
        st.dataframe(
            pd.DataFrame([p.__dict__ for p in rep.pairs]), hide_index=True, width="stretch", key="agreement_pairs"
        )
    st.caption(rep.signature)
