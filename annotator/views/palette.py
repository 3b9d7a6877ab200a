"""The Edit view's palette: the CAUs a dance of this type can use (searchable), their beats, and a 3D preview of a
CAU's clip. The CAUs used last are one of the suggestion strip's sources (:mod:`choreo.annotator.views.strip`)."""

from __future__ import annotations

import pandas as pd
import streamlit as st

from choreo.annotator import state, widgets
from choreo.annotator.figures import fit_3d
from choreo.annotator.text import plain, plain_html
from choreo.dataset.store import DatasetError

TOKENS_IN_PALETTE = ("NIL", "HOLD")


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


def clip_figure(ds, t: dict, cau: str):
    """(3D figure of the CAU's clip, a line about the clip), or (None, why there is none)."""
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
        title=plain_html(f"{cau}: {clip['clip_id']}"),
    )
    fig.update_layout(height=380, margin=dict(l=0, r=0, t=40, b=0))
    fit_3d(fig)
    return (
        fig,
        f"clip {clip['clip_id']}: frames {clip['start_frame']:g}-{clip['end_frame']:g} of {clip['c3d_id']}, "
        f"{'' if pd.isna(clip['n_beats']) else int(clip['n_beats'])} beats",
    )


def _matching(pal: pd.DataFrame, query: str) -> pd.DataFrame:
    q = query.strip().lower()
    if q and not pal.empty:
        pal = pal[[q in f"{r.cau} {r.beats} beats".lower() for r in pal.itertuples()]]
    return pal


def palette_prepare(ds, dance_type: str) -> None:
    """Give the palette's fields their values for this run before anything above the palette reads them (the steps
    lane, drawn first so that its answer to an edit reaches the browser early in the run): the CAU as the palette
    will show it, that CAU's own beats when it has just been chosen, click places. :func:`palette_panel` then draws
    the fields with these values."""
    pal = palette_of(str(ds.root), state.revision(), dance_type)
    widgets.CAU_SEARCH.restore("")
    pal = _matching(pal, str(widgets.CAU_SEARCH.get()))
    widgets.CLICK_PLACES.restore(False)
    if pal.empty:
        return
    caus = set(pal["cau"])
    widgets.PALETTE_CAU.restore(pal["cau"].iloc[0], dance_type, valid=lambda c: c in caus)
    cau = widgets.PALETTE_CAU.get()
    if cau not in caus:
        return
    nominal = int(pal.set_index("cau").loc[cau, "beats"])
    if widgets.BEATS_FOR.get() != cau:  # another CAU: its own number of beats
        widgets.STEP_BEATS.set(nominal)
        widgets.BEATS_FOR.set(cau)
    widgets.STEP_BEATS.restore(nominal, cau)


def palette_panel(ds, t: dict, dance_type: str) -> tuple[str | None, int]:
    """The palette's fields; returns (the chosen CAU or None when none matches, its beats)."""
    st.markdown("**Palette**")
    pal = palette_of(str(ds.root), state.revision(), dance_type)
    widgets.CAU_SEARCH.restore("")
    q = widgets.CAU_SEARCH.remember(
        st.text_input("Search CAUs", key=widgets.CAU_SEARCH.name, placeholder="e.g. W-3 or 6 beats")
    )
    pal = _matching(pal, q)
    if pal.empty:
        st.info("No CAU of this dance type matches.")
        return None, 1
    info = {
        r.cau: f"{r.cau} - {r.beats} beats"
        + (f" - {r.clips} clip" + ("s" if r.clips != 1 else "") if r.kind == "motion" else f" - {r.kind}")
        for r in pal.itertuples()
    }
    widgets.PALETTE_CAU.restore(pal["cau"].iloc[0], dance_type, valid=lambda c: c in info)
    cau = st.selectbox("CAU", list(pal["cau"]), key=widgets.PALETTE_CAU.name, format_func=lambda c: info.get(c, c))
    widgets.PALETTE_CAU.remember(cau, dance_type)
    nominal = int(pal.set_index("cau").loc[cau, "beats"])
    if widgets.BEATS_FOR.get() != cau:  # another CAU: its own number of beats
        widgets.STEP_BEATS.set(nominal)
        widgets.BEATS_FOR.set(cau)
    widgets.STEP_BEATS.restore(nominal, cau)  # (not 1, the field's least, after a page change)
    n = widgets.STEP_BEATS.remember(
        st.number_input("Beats", 1, 64, key=widgets.STEP_BEATS.name, disabled=cau == "NIL"), cau
    )
    if cau == "NIL":
        n = 1
    widgets.CLICK_PLACES.restore(False)
    widgets.CLICK_PLACES.remember(
        st.toggle(
            "Click places it",
            key=widgets.CLICK_PLACES.name,
            help="A click on a beat of the figure places this CAU there",
        )
    )
    widgets.CLIP_PREVIEW.restore(False)
    if widgets.CLIP_PREVIEW.remember(st.toggle("3D preview of its clip", key=widgets.CLIP_PREVIEW.name)):
        try:
            fig, note = clip_figure(ds, t, cau)
        except DatasetError as exc:
            fig, note = None, str(exc)
        if fig is not None:
            st.plotly_chart(fig, width="stretch", key="clip_fig")
        st.caption(plain(note))
    return cau, int(n)
