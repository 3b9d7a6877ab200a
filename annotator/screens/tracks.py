"""Tracks: every track with its type, length, tempo, annotation status and findings; add music and extract its
features."""

import time

import streamlit as st

from choreo.annotator import state, widgets
from choreo.annotator.text import plain
from choreo.annotator.uploads import MAX_UPLOAD_AUDIO_BYTES, DuplicateUpload, add_track_upload, feature_queue
from choreo.dataset.records import known_dance_types
from choreo.dataset.store import DatasetError

ds = state.dataset()
m = ds.manifest()
dance_types = known_dance_types(m.dance_types)  # the release's and the dataset's declared ones
st.title("Tracks")
st.caption(f"Dataset {plain(ds.root)} - revision {m.revision} - {plain(m.message)}")
overview = state.track_overview()
if overview.empty:
    st.info("This dataset has no tracks yet: add music below.")
else:
    c1, c2, c3, c4 = st.columns(4)
    c1.metric("Tracks", len(overview))
    c2.metric("Dances", int(overview["dances"].sum()))
    c3.metric("Approved tracks", int((overview["status"] == "approved").sum()))
    c4.metric("Tracks with errors", int((overview["errors"] > 0).sum()))
    kinds = st.multiselect(
        "Dance type",
        sorted(overview["type"].unique()),
        default=sorted(overview["type"].unique()),
        format_func=lambda k: f"{k} ({dance_types.get(k, k)})",
        key="tracks_types",
    )
    shown = overview[overview["type"].isin(kinds)].copy()
    badge = {"none": "⚪ none", "draft": "🟡 draft", "submitted": "🔵 submitted", "approved": "🟢 approved"}
    shown["status"] = shown["status"].map(badge)
    shown["checks"] = [
        ("⛔ " + str(e) + " errors" if e else "") + (" ⚠️ " + str(w) + " warnings" if w else "") or "✅ clean"
        for e, w in zip(shown["errors"], shown["warnings"])
    ]
    n = widgets.TRACKS_TABLE_N.get()
    ev = st.dataframe(
        shown[
            [
                "track",
                "type",
                "title",
                "length_s",
                "tempo_bpm",
                "grid",
                "dances",
                "status",
                "annotators",
                "checks",
                "audio",
            ]
        ],
        hide_index=True,
        width="stretch",
        key=f"tracks_table_{n}",
        on_select="rerun",
        selection_mode="single-row",
        column_config={
            "length_s": st.column_config.NumberColumn("length [s]", format="%.1f"),
            "tempo_bpm": st.column_config.NumberColumn("tempo [bpm]", format="%.1f"),
        },
    )
    st.caption("Choose a track's row to annotate it.")
    if ev.selection.rows:
        state.open_link("annotate?track=" + str(shown.iloc[ev.selection.rows[0]]["track"]), widgets.TRACKS_TABLE_N)

st.subheader("Add music")
admin = state.may("manage_tracks")  # the dataset layer refuses others too; this only hides what they cannot do
if not admin:
    st.caption(
        "Adding tracks, extracting features and correcting beat grids need an admin account (`choreo users list` "
        "shows who has one)."
    )
else:
    with st.form("add_track", clear_on_submit=True):
        up = st.file_uploader(
            "Audio file (MP3, WAV, FLAC, OGG)",
            type=["mp3", "wav", "flac", "ogg"],
            max_upload_size=MAX_UPLOAD_AUDIO_BYTES // 2**20,
        )
        c1, c2 = st.columns(2)
        dtype = c1.selectbox("Dance type", list(dance_types), format_func=lambda k: f"{k} ({dance_types[k]})")
        title = c2.text_input("Title (optional)")
        go = st.form_submit_button("Add and extract features", type="primary")
    if go:
        if up is None:
            st.error("Choose an audio file first.")
        else:
            state.lock_note(ds)
            try:
                tr = add_track_upload(ds, up.name, up.getvalue(), dtype, title or None, actor=state.actor())
            except DuplicateUpload as exc:
                widgets.DUPLICATE_TRACK.set((str(exc), exc.existing))
            except DatasetError as exc:
                st.error(f"Not added: {plain(exc)}")
            else:
                st.success(f"Added {plain(tr.track_id)} ({tr.duration_s:.1f} s); its features are being extracted.")
                widgets.EXTRACT.set([tr.track_id])

if widgets.DUPLICATE_TRACK.present:
    msg, existing = widgets.DUPLICATE_TRACK.get()
    st.warning(f"Not added: {plain(msg)}")
    if st.button(f"Open {plain(existing)} on Annotate", key="open_duplicate"):
        widgets.DUPLICATE_TRACK.pop()
        state.open_link(f"annotate?track={existing}", widgets.TRACKS_TABLE_N)

todo = widgets.EXTRACT.pop()  # an upload or the button below asked for features
queue = feature_queue(ds) if admin else None
if todo and queue is not None:
    queue.submit(todo, actor=state.actor())  # returns at once: the server computes them while the page goes on


def _features_progress() -> None:
    """The background request's progress, polled every second while it runs; when it ends, the page reruns once
    so that the table shows the new grid."""
    if queue is None:
        return
    p = queue.current()
    if p is None:
        return
    if not p.finished:
        st.progress(min(p.fraction, 1.0), text=plain(p.words()))
        st.caption("The page stays usable meanwhile; the features are saved as each track finishes.")
        return
    if running_when_drawn:  # it ended since the page was drawn: draw the page again, with the results
        st.rerun(scope="app")
    (st.error if p.state == "failed" else st.success)(plain(p.words()) + (f": {plain(p.error)}" if p.error else ""))
    if p.summary:
        with st.expander("Report of the run"):
            st.code(p.summary, language=None)
    if p.state == "done" and len(p.track_ids) == 1 and time.monotonic() - p.started_at_s < 600:
        if st.button(f"Annotate {plain(p.track_ids[0])}", key="annotate_extracted"):
            state.open_link(f"annotate?track={p.track_ids[0]}", widgets.TRACKS_TABLE_N)


running_when_drawn = queue is not None and queue.busy
st.fragment(_features_progress, run_every=1.0 if running_when_drawn else None)()

# while a request runs, the tracks it computes are still missing: no second button for them
missing = [] if overview.empty or not admin or running_when_drawn else state.tracks_without_features()
if missing:
    no_grid = set(overview.loc[overview["grid"] == "none", "track"])
    st.caption(
        f"{len(missing)} track{'s' if len(missing) != 1 else ''} with audio but no music features yet (activations, "
        "chroma"
        + (f", and for {len(no_grid & set(missing))} no beat grid" if no_grid & set(missing) else "")
        + "): "
        + plain(", ".join(missing[:8]))
        + (" ..." if len(missing) > 8 else "")
        + ". A grid that is already corrected stays as it is."
    )
    st.button(  # a callback: the click's own run submits them, and the page then shows their progress
        f"Extract features of {len(missing)} track{'s' if len(missing) != 1 else ''}",
        key="extract_missing",
        on_click=lambda: widgets.EXTRACT.set(missing),
    )
