"""The Grid view: the music-analysis corrections applied to a candidate beat grid, shown with the dance on it, then
saved as the track's corrected grid (the detected grid is kept beside it)."""

from __future__ import annotations

import pandas as pd
import streamlit as st

from choreo.annotator import session, state, widgets
from choreo.annotator.figures import figure
from choreo.annotator.text import plain
from choreo.annotator.twin_charts import show_figure
from choreo.dataset.music.placement import placement
from choreo.dataset.store import DatasetError


def grid_view(ds, tr, row, e: session.Edit, tg, place) -> None:
    from choreo.dataset.music import grid as g
    from choreo.dataset.music.extract import ACT_FPS
    from choreo.dataset.music.pipeline import save_corrected_grid

    track_id = str(tr["track_id"])
    if tg is None:
        st.info("This track has no beat grid to correct yet: extract its features on the Tracks page.")
        return
    candidate, base = widgets.GRID_CANDIDATE.of(track_id), widgets.GRID_BASE.of(track_id)
    cand = candidate.get_or(tg.grid)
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
            base.setdefault(tg.grid)  # what the candidate was built on, for the save's conflict check
            candidate.set(cand)
            st.rerun()
        except ValueError as exc:
            st.error(plain(exc))
    admin = state.may("manage_tracks")  # the dataset layer refuses others too: this only disables the buttons
    if b[1].button(
        "Save as corrected grid",
        key="grid_save",
        type="primary",
        disabled=cand.equals(tg.grid) or not state.annotator() or not admin,
    ):
        try:
            save_corrected_grid(ds, track_id, cand, expected=base.get_or(tg.grid), actor=state.actor())
        except DatasetError as exc:
            st.error(plain(exc))
        else:
            candidate.pop()
            base.pop()
            st.success("Saved the corrected grid; the detected grid is kept beside it.")
            st.rerun()
    if b[2].button("Discard candidate", key="grid_discard", disabled=cand.equals(tg.grid)):
        candidate.pop()
        base.pop()
        st.rerun()
    if tg.which == "corrected" and b[3].button("Reset to detected grid", key="grid_reset", disabled=not admin):
        try:
            save_corrected_grid(ds, track_id, None, actor=state.actor())
        except DatasetError as exc:
            st.error(plain(exc))
        else:
            st.rerun()
    if not admin:
        st.caption("Saving a corrected grid needs an admin account: try corrections here, an admin saves them.")
    cplace = placement(row, cand.times_s)
    show_figure(
        figure(
            tr, row, e.history.present, cand, cplace, float(tr["duration_s"]) if pd.notna(tr["duration_s"]) else None
        ),
        "grid_figure",
    )
