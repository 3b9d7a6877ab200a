"""Annotate: lay CAU steps on a track's beat grid, correct the grid, preview, submit and review, see history and
agreement."""

import pandas as pd
import streamlit as st

from choreo.annotator import session, state, widgets
from choreo.annotator.figures import AXES
from choreo.annotator.text import plain
from choreo.annotator.views.agreement import agreement_view
from choreo.annotator.views.conflict import conflict_box
from choreo.annotator.views.dance import dance_caption, list_dances
from choreo.annotator.views.edit import edit_fragment, edit_music
from choreo.annotator.views.grid import grid_view
from choreo.annotator.views.new_dance import new_dance_form
from choreo.annotator.views.preview import preview_view
from choreo.annotator.views.review import review_view
from choreo.dataset import annotation, editing
from choreo.dataset.choreography import current_row, latest, steps_of
from choreo.dataset.music.pipeline import beats_per_bar_by_type
from choreo.dataset.music.placement import dance_beat_times, placement

who, autosave = state.annotator(), state.autosave()
widgets.X_AXIS.restore("seconds", valid=lambda v: v in AXES)  # read by the figures before its radio is drawn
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
# A link (from Tracks or Validate) names the track and dance in the URL; it applies when the tab opens.
first_run = not widgets.ANNOTATE_OPENED.get()
widgets.ANNOTATE_OPENED.set(True)
# Streamlit forgets a page's widgets once another page has run: coming back from Library or Tracks, the track and
# dance this tab was on are put back (a link below still wins).
was = widgets.ANNOTATE_LAST.get()
if not widgets.TRACK.present and was and was["track"] in track_ids:
    widgets.TRACK.set(was["track"])
    (widgets.DANCE if was["dance"] == NEW else widgets.DANCE_NEXT).set(was["dance"])
if first_run and st.query_params.get("track") in track_ids:
    widgets.TRACK.set(st.query_params.get("track"))
opened = widgets.OPEN.pop()  # a row chosen on Tracks or Validate, in this tab
if opened and opened.get("track") in track_ids:
    widgets.TRACK.set(opened["track"])
    if opened.get("dance"):
        widgets.DANCE_NEXT.set(opened["dance"])
c1, c2 = st.columns([1, 2])
track_id = c1.selectbox(
    "Track",
    track_ids,
    key=widgets.TRACK.name,
    format_func=lambda k: f"{k} - {tracks.set_index('track_id').loc[k, 'title']}",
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
nxt = widgets.DANCE_NEXT.pop() or wanted  # just created, or asked for by a link
if nxt is not None and (nxt in cids or nxt in by_name):
    widgets.DANCE.set(nxt if nxt in cids else by_name[nxt])
if widgets.DANCE.get() not in cids + [NEW]:
    widgets.DANCE.pop()
dance = c2.selectbox("Dance", cids + [NEW], key=widgets.DANCE.name, format_func=lambda c: labels.get(c, c))
list_dances(track_id, cids, read_at)  # an Edit click reruns the page when another person adds a dance here
widgets.ANNOTATE_LAST.set({"track": track_id, "dance": dance})

tg = state.grid(track_id)
grid = tg.grid if tg is not None else None
grid_note = "" if tg is None else f"{tg.which} grid, {len(grid)} beats, {grid.tempo_bpm():.1f} bpm"


# Not st.stop() after the form: a run that stops early keeps the values of the widgets it did not draw, while the
# browser drops them and draws them again from their defaults (the Grid view's fields, the Edit view's).
if dance == NEW:
    new_dance_form(ds, tr, grid, grid_note, who, duration_s, declared, state.actor())
else:
    row = mine[mine["choreography_id"] == dance].iloc[0]
    cid, rev = str(row["choreography_id"]), int(row["revision"])
    st.query_params["dance"] = cid
    # A burst of autosaved edits ends, as one revision, when the person switches dance or rests (checked here, at each
    # rerun).
    ended = session.end_bursts(ds, idle_only=True)
    before = widgets.EDITING.get()
    if before not in (None, cid):
        ended += [before] if session.end_burst(ds, before) else []
    widgets.EDITING.set(cid)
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
                f"{plain(track_id)} has no beat grid yet: beats shown are evenly spaced at the tempo this dance "
                f"implies ({grid.tempo_bpm():.1f} bpm). Extract features on the Tracks page for the tracker's grid."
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
        actor=state.actor(),
    )
    if e.working is not None and e.working_ctx is None:  # a burst restored from a closed tab ends on this page's grid
        e.working_ctx = ctx

    if e.conflict is not None:
        conflict_box(ds, e, ctx)

    VIEWS = ["Edit", "Grid", "Preview", "Review & history", "Agreement"]
    # Back from another page or the new-dance form: the view this dance was left on (a new dance or a link: Edit).
    widgets.VIEW.restore("Edit", cid, valid=lambda v: v in VIEWS)
    view = widgets.VIEW.remember(
        st.radio("View", VIEWS, horizontal=True, key=widgets.VIEW.name, label_visibility="collapsed"), cid
    )
    widgets.PAGE_STALE.pop()  # this run reads the dataset as it is now

    if view == "Edit":  # a fragment: an edit reruns the figure and the steps, not the page (see edit_fragment)
        edit_music(tr, row, specs, grid, place, duration_s)  # the music chart does not change with an edit
        edit_fragment(ds, t, tr, row, cid, ctx, grid, place, beat_times, duration_s, autosave, grid_note)
    else:
        st.caption(dance_caption(row, e, place, grid, grid_note))
    if view == "Grid":
        grid_view(ds, tr, row, e, tg, place)
    elif view == "Preview":
        preview_view(ds, t, tr, row, e, beat_times)
    elif view == "Review & history":
        review_view(ds, t, row, e, ctx)
    elif view == "Agreement":
        agreement_view(t, track_id)
