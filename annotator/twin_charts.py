"""The track figure drawn as two charts on one time axis: the music rows, which an edit leaves as they are, and the
steps row under them, the only part drawn again after an edit; a zoom or scroll on either moves both.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import streamlit as st

if TYPE_CHECKING:
    from choreo.annotator.figures import PlainFigure

MUSIC_META, STEPS_META = "choreo-music", "choreo-steps"  # layout.meta: the page's scripts find the two charts by it
CURSOR_SHAPE = "beat cursor"  # the name of the steps chart's cursor line, which the zoom script follows
DRAFT_TRACE = "model draft"  # the steps chart's lane of a model's draft, which the zoom script brings into view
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
    // The view follows the beat cursor: when it moves (a placement, a key, a click) to outside the span shown, the
    // span moves to show it a quarter in, its width kept; a scroll of the person's own is left alone meanwhile.
    const c = s && (s.layout.shapes || []).find(x => x.name === '"""
    + CURSOR_SHAPE
    + """');
    if (c && s.__choreoCursor !== c.x0) {
      s.__choreoCursor = c.x0;
      window.__choreoShow(Number(c.x0), 0.25);
    }
    // ... and a model draft when one appears (or changes): its first step comes into view
    const d = s && (s.data || []).find(t => t.name === '"""
    + DRAFT_TRACE
    + """');
    const first = d && d.base && d.base.length ? Number(d.base[0]) : null;
    if (s && s.__choreoDraft !== first) {
      s.__choreoDraft = first;
      if (first !== null) window.__choreoShow(first, 0.1);
    }
  };
  // Show time x [s] in both charts when it is outside the span shown: the span moves, its width kept, so that x is
  // ``lead`` of the way in. The player calls it with the playhead (a new page of music as it plays on, as in ELAN).
  window.__choreoShow = (x, lead) => {
    const m = charts('"""
    + MUSIC_META
    + """').pop(), s = charts('"""
    + STEPS_META
    + """').pop();
    const r = span(s || m);
    if (!r || (x >= r[0] && x <= r[1])) return;
    const w = r[1] - r[0], to = [x - lead * w, x + (1 - lead) * w];
    if (s) setSpan(s, to);
    if (m) setSpan(m, to);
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


def split_figure(spec: dict, height: int, steps_trace: str) -> tuple[dict, dict | None]:
    """(music, steps): a track figure's JSON cut into two charts, the music rows and the bottom (steps) row.

    Streamlit gives a chart a new element whenever its content changes, and the browser
    then draws it from scratch: with the music and the steps in one chart every edit
    redrew 5 minutes of waveform, activations and chroma. Cut in two, the music chart's
    content stays the same across edits (the browser keeps it as drawn) and only the
    small steps chart is drawn again. Both keep the figure's x range and margins, so their
    time axes line up. Without a steps row (no trace named ``steps_trace``) there is nothing to cut: (spec, None).
    """
    spec = {**spec, "layout": fixed_margins(spec["layout"])}
    layout = spec["layout"]
    ys = sorted((k for k in layout if k.startswith("yaxis")), key=lambda k: int(k[5:] or 1))
    if len(ys) < 2 or not any(d.get("name") == steps_trace for d in spec["data"]):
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


FIGURE_CONFIG = {"scrollZoom": True, "displaylogo": False}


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
