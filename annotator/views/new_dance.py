"""The form that starts a dance on a track: its first grid beat picked on the figure or typed, heard, then created."""

from __future__ import annotations

import streamlit as st

from choreo.annotator import widgets
from choreo.annotator.figures import figure, figure_pick
from choreo.annotator.text import plain
from choreo.annotator.twin_charts import show_figure
from choreo.annotator.views.dance import audio
from choreo.dataset import annotation
from choreo.dataset.records import known_dance_types
from choreo.dataset.store import DatasetError


def on_new_start() -> None:
    """A click on the new dance's figure picks the grid beat it starts on."""
    beats = figure_pick(widgets.NEW_FIGURE.get(), widgets.NEW_TRACES.get())[0]
    if beats:
        widgets.NEW_START.set(beats[0])


def new_dance_form(
    ds, tr, grid, grid_note: str, who: str, duration_s: float | None, declared: tuple, actor: object = None
) -> None:
    """The form for a new dance on track ``tr`` (``grid``: the track's beat grid, or None; ``declared``: the dataset's
    declared dance types; ``actor``: the signed-in session, with accounts)."""
    track_id, dance_type = str(tr["track_id"]), str(tr["dance_type"])
    st.query_params.pop("dance", None)
    kind = known_dance_types(declared).get(dance_type, dance_type)
    st.subheader(f"New {plain(kind)} dance on {plain(track_id)}")
    if grid is None:
        st.warning(
            "This track has no beat grid yet: extract its features on the Tracks page first, so steps land on the beat."
        )
        return
    widgets.NEW_START.setdefault(0)
    fig = figure(
        tr,
        None,
        (),
        grid,
        None,
        duration_s,
        height=460,
        axis=widgets.X_AXIS.get(),
        start_beat=int(widgets.NEW_START.get()),
    )
    widgets.NEW_TRACES.set(fig.names)
    show_figure(fig, widgets.NEW_FIGURE.name, on_select=on_new_start, selection_mode="points")
    st.caption("Click the beat mark where the dance starts (listen below), or type it.")
    start = st.number_input(
        "Starts on grid beat",
        0,
        len(grid) - 1,
        key=widgets.NEW_START.name,
        help=f"Grid beat 0 is at {grid.times_s[0]:.2f} s; beat in bar 1 is a downbeat",
    )
    st.caption(
        f"Grid beat {start} sounds at {grid.times_s[start]:.2f} s (beat {grid.beat_in_bar[start]} of its bar). "
        f"{plain(grid_note)}"
    )
    audio(tr, float(grid.times_s[start]))
    name = st.text_input(
        "Name (optional)",
        key=widgets.NEW_NAME.name,
        max_chars=annotation.NAME_MAX,
        placeholder="e.g. Waltz, second verse",
        help="What the dance is called in the Dance list; its id is made from the track and your name either way.",
    )
    if st.button("Create the dance", type="primary", disabled=not who, key="create_dance"):
        try:
            row = annotation.new_dance(ds, track_id, who, grid.times_s, int(start), actor=actor, name=name)
        except DatasetError as exc:
            st.error(plain(exc))
        else:
            widgets.DANCE_NEXT.set(row.choreography_id)
            widgets.NEW_NAME.pop()
            widgets.VIEW.set("Edit")  # a new dance opens where it is edited
            st.rerun()
