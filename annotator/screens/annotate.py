"""Annotate: lay CAU steps on a track's beat grid, correct the grid, preview, submit and review, see history and
agreement."""

import pandas as pd
import streamlit as st

from choreo.annotator import session, state, views
from choreo.dataset import annotation, editing
from choreo.dataset.choreography import current_row, latest, steps_of
from choreo.dataset.music.pipeline import beats_per_bar_by_type
from choreo.dataset.music.placement import dance_beat_times, placement
from choreo.dataset.records import known_dance_types
from choreo.dataset.store import DatasetError

who, autosave = state.annotator(), state.autosave()
views.restore("x_axis", "seconds", valid=lambda v: v in views.AXES)  # read by the figures before its radio is drawn
ds = state.dataset()
declared = ds.manifest().dance_types
read_at = state.revision()  # before the tables: a change between the two reads is seen again, not missed
t = state.tables()
tracks = t["tracks"].sort_values("track_id")
st.title("Annotate")
if tracks.empty:
    st.info("This dataset has no tracks yet: add music on the Tracks page.")
    st.stop()

track_ids = list(tracks["track_id"].astype(str))
NEW = "+ new dance"
LAST_OPEN = "_annotate_last"  # {"track", "dance"} this tab last showed: not a widget's key, so it outlives the page
# A link (from Tracks or Validate) names the track and dance in the URL; it applies when the tab opens.
first_run = not st.session_state.get("_annotate_opened")
st.session_state["_annotate_opened"] = True
# Streamlit forgets a page's widgets once another page has run: coming back from Library or Tracks, the track and
# dance this tab was on are put back (a link below still wins).
was = st.session_state.get(LAST_OPEN)
if "track" not in st.session_state and was and was["track"] in track_ids:
    st.session_state["track"] = was["track"]
    st.session_state["dance" if was["dance"] == NEW else "_dance_next"] = was["dance"]
if first_run and st.query_params.get("track") in track_ids:
    st.session_state["track"] = st.query_params.get("track")
opened = st.session_state.pop("_open", None)  # a row chosen on Tracks or Validate, in this tab
if opened and opened.get("track") in track_ids:
    st.session_state["track"] = opened["track"]
    if opened.get("dance"):
        st.session_state["_dance_next"] = opened["dance"]
c1, c2 = st.columns([1, 2])
track_id = c1.selectbox(
    "Track", track_ids, key="track", format_func=lambda k: f"{k} - {tracks.set_index('track_id').loc[k, 'title']}"
)
st.query_params["track"] = track_id
tr = tracks[tracks["track_id"] == track_id].iloc[0]
dance_type = str(tr["dance_type"])
duration_s = float(tr["duration_s"]) if pd.notna(tr["duration_s"]) else None
ch_all = t["choreographies"]
ch = latest(ch_all)
mine = ch[ch["track_id"] == track_id].sort_values("name")
# The dance is held by its choreography_id. A selectbox sends back the label it showed, so a label
# must never change while the dance is open: no revision number or status in it (a save would
# change it and the selector would fall back to another dance), only the id and who created it.
cids = list(mine["choreography_id"].astype(str))
creators = annotation.creators(ch_all)
labels = {
    str(r.choreography_id): (
        str(r.name) if str(r.name) == str(r.choreography_id) else f"{r.name} ({r.choreography_id})"
    )
    + f" - by {creators.get(str(r.choreography_id), r.annotator)}"
    for r in mine.itertuples()
}
by_name = {str(n): str(c) for n, c in zip(mine["name"], mine["choreography_id"])}
wanted = st.query_params.get("dance") if first_run else None
nxt = st.session_state.pop("_dance_next", None) or wanted  # just created, or asked for by a link
if nxt is not None and (nxt in cids or nxt in by_name):
    st.session_state["dance"] = nxt if nxt in cids else by_name[nxt]
if st.session_state.get("dance") not in cids + [NEW]:
    st.session_state.pop("dance", None)
dance = c2.selectbox("Dance", cids + [NEW], key="dance", format_func=lambda c: labels.get(c, c))
views.list_dances(track_id, cids, read_at)  # an Edit click reruns the page when another person adds a dance here
st.session_state[LAST_OPEN] = {"track": track_id, "dance": dance}

tg = state.grid(track_id)
grid = tg.grid if tg is not None else None
grid_note = "" if tg is None else f"{tg.which} grid, {len(grid)} beats, {grid.tempo_bpm():.1f} bpm"


def new_dance_form() -> None:
    """The form that starts a dance: its first beat picked on the figure or typed."""
    st.query_params.pop("dance", None)
    st.subheader(f"New {known_dance_types(declared).get(dance_type, dance_type)} dance on {track_id}")
    if grid is None:
        st.warning(
            "This track has no beat grid yet: extract its features on the Tracks page first, so steps land on the beat."
        )
        return
    st.session_state.setdefault("new_start", 0)
    fig = views.figure(
        tr,
        None,
        (),
        grid,
        None,
        duration_s,
        height=460,
        axis=st.session_state.get("x_axis", "seconds"),
        start_beat=int(st.session_state["new_start"]),
    )
    st.session_state["_new_traces"] = fig.names
    views.show_figure(fig, "new_figure", on_select=views.on_new_start, selection_mode="points")
    st.caption("Click the beat mark where the dance starts (listen below), or type it.")
    start = st.number_input(
        "Starts on grid beat",
        0,
        len(grid) - 1,
        key="new_start",
        help=f"Grid beat 0 is at {grid.times_s[0]:.2f} s; beat in bar 1 is a downbeat",
    )
    st.caption(
        f"Grid beat {start} sounds at {grid.times_s[start]:.2f} s (beat {grid.beat_in_bar[start]} of its bar). "
        f"{grid_note}"
    )
    views.audio(tr, float(grid.times_s[start]), "new_audio")
    if st.button("Create the dance", type="primary", disabled=not who, key="create_dance"):
        try:
            row = annotation.new_dance(ds, track_id, who, grid.times_s, int(start))
        except DatasetError as exc:
            st.error(str(exc))
        else:
            st.session_state["_dance_next"] = row.choreography_id
            st.session_state["view"] = "Edit"  # a new dance opens where it is edited
            st.rerun()


# Not st.stop() after the form: a run that stops early keeps the values of the widgets it did not draw, while the
# browser drops them and draws them again from their defaults (the Grid view's fields, the Edit view's).
if dance == NEW:
    new_dance_form()
else:
    row = mine[mine["choreography_id"] == dance].iloc[0]
    cid, rev = str(row["choreography_id"]), int(row["revision"])
    st.query_params["dance"] = cid
    # A burst of autosaved edits ends, as one revision, when the person switches dance or rests (checked here, at each
    # rerun).
    ended = session.end_bursts(ds, idle_only=True)
    if st.session_state.get("_editing") not in (None, cid):
        ended += [st.session_state["_editing"]] if session.end_burst(ds, st.session_state["_editing"]) else []
    st.session_state["_editing"] = cid
    if ended:  # the tables read above are one revision behind
        t = state.tables()
        ch_all = t["choreographies"]
        row = current_row(ch_all, cid)
        cid, rev = str(row["choreography_id"]), int(row["revision"])
    saved_specs = editing.specs_from_steps(steps_of(t["steps"], cid, rev))
    e = session.load(ds, cid, rev, saved_specs, who)
    specs = e.history.present
    budget = sum(s.n_beats for s in specs)

    if grid is None:
        bpb = beats_per_bar_by_type(declared).get(dance_type, 4)
        grid = state.implied_grid(
            float(row["start_s"]),
            None if pd.isna(row["end_s"]) else float(row["end_s"]),
            sum(s.n_beats for s in saved_specs),
            duration_s or float(row["end_s"] or 0) + 10,
            bpb,
        )
        if grid is not None:
            st.warning(
                f"{track_id} has no beat grid yet: beats shown are evenly spaced at the tempo this dance implies "
                f"({grid.tempo_bpm():.1f} bpm). Extract features on the Tracks page for the tracker's grid."
            )
            grid_note = f"implied grid, {grid.tempo_bpm():.1f} bpm"
    place = placement(row, grid.times_s) if grid is not None else None
    beat_times = dance_beat_times(grid.times_s, place.offset_beat, budget) if grid is not None else None
    creator = creators.get(cid, str(row["annotator"]))
    # The grid the page shows, the tracker's or the implied one: a save whose beats change moves the end time along
    # it, so an implied grid keeps its tempo (a fixed end time made the next page imply another tempo, every beat
    # moving).
    ctx = session.SaveContext(
        who,
        None if grid is None else grid.times_s,
        None if place is None else place.offset_beat,
        ask=annotation.edit_warning(str(row["status"]), creator, who) if who else None,
    )
    if e.working is not None and e.working_ctx is None:  # a burst restored from a closed tab ends on this page's grid
        e.working_ctx = ctx

    if e.conflict is not None:
        views.conflict_box(ds, e, ctx)

    VIEWS = ["Edit", "Grid", "Preview", "Review & history", "Agreement"]
    # Back from another page or the new-dance form: the view this dance was left on (a new dance or a link: Edit).
    views.restore("view", "Edit", cid, valid=lambda v: v in VIEWS)
    view = views.remember(
        "view", st.radio("View", VIEWS, horizontal=True, key="view", label_visibility="collapsed"), cid
    )
    st.session_state.pop(session.PAGE_STALE, None)  # this run reads the dataset as it is now

    if view == "Edit":  # a fragment: an edit reruns the figure and the steps, not the page (see views.edit_fragment)
        views.edit_music(tr, row, specs, grid, place, duration_s)  # the music chart does not change with an edit
        views.edit_fragment(ds, t, tr, row, cid, ctx, grid, place, beat_times, duration_s, autosave, grid_note)
    else:
        st.caption(views.dance_caption(row, e, place, grid, grid_note))
    if view == "Grid":
        views.grid_view(ds, tr, row, e, tg, place)
    elif view == "Preview":
        views.preview_view(ds, t, tr, row, e, beat_times)
    elif view == "Review & history":
        views.review_view(ds, t, row, e, ctx)
    elif view == "Agreement":
        views.agreement_view(t, track_id)
