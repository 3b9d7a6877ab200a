"""Library: upload C3D files, look at markers and skeleton in 3D, the gap report, define and edit clips, kinematic
beats."""

import numpy as np
import pandas as pd
import streamlit as st

from choreo.annotator import state, widgets
from choreo.annotator.figures import fit_3d
from choreo.annotator.text import plain, plain_html
from choreo.annotator.uploads import MAX_UPLOAD_C3D_BYTES, DuplicateUpload, add_c3d_upload
from choreo.dataset.mocap.clip_beats import detect_kinematic_beats
from choreo.dataset.mocap.clips import ClipValues, add_clip, delete_clip, edit_clip
from choreo.dataset.mocap.gaps import gap_report
from choreo.dataset.mocap.ingest import gaps_table, load_markers
from choreo.dataset.mocap.plot import animation_figure
from choreo.dataset.mocap.skeleton_store import load_skeleton
from choreo.dataset.store import DatasetError
from choreo.dataset.timebase import implied_tempo_bpm

who = state.annotator()
ds = state.dataset()
t = state.tables()
st.title("Library")

# The dataset layer refuses an account that may not change the library; the page only hides what it cannot do.
admin = state.may("manage_library")
can_edit = bool(who) and admin
if not admin:
    st.caption("Uploading C3D files and defining clips need an admin account: this page shows the library.")
else:
    with st.expander("Upload C3D files", expanded=t["c3d_files"].empty):
        with st.form("c3d_upload", clear_on_submit=True):
            ups = st.file_uploader(
                "C3D files",
                type=["c3d"],
                accept_multiple_files=True,
                max_upload_size=MAX_UPLOAD_C3D_BYTES // 2**20,
                key="c3d_files_up",
            )
            go = st.form_submit_button("Add to the library", type="primary")
        if go:
            if ups:
                state.lock_note(ds)
            for up in ups or []:
                try:
                    res = add_c3d_upload(ds, up.name, up.getvalue(), actor=state.actor())
                except DuplicateUpload as exc:
                    st.warning(f"{plain(exc)}: it is shown below.")
                    widgets.LIB_C3D.set(exc.existing)
                except DatasetError as exc:
                    st.error(f"Not added: {plain(exc)}")
                else:
                    st.success(
                        f"{plain(up.name)}: {res.status} as {plain(res.c3d_id)} ({res.n_frames} frames, "
                        f"{res.n_markers} markers at "
                        f"{res.frame_rate_hz:g} Hz, "
                        f"{res.markers_with_gaps} markers with gaps)"
                    )
                    widgets.LIB_C3D.set(res.c3d_id)
            t = state.tables()

files = t["c3d_files"].sort_values("c3d_id")
stored = files[files["sha256"].notna()]
if stored.empty:
    st.info("No C3D file is stored in this dataset yet: upload one above.")
    st.stop()
clips = t["clips"]
ids = list(stored["c3d_id"].astype(str))
want_clip = st.query_params.get("clip")
want_c3d = st.query_params.get("c3d")
if want_clip in set(clips["clip_id"]) and widgets.CLIP_FROM_URL.get() != want_clip:
    widgets.CLIP_FROM_URL.set(want_clip)
    widgets.LIB_C3D.set(str(clips.set_index("clip_id").loc[want_clip, "c3d_id"]))
    widgets.LIB_CLIP.set(want_clip)
elif want_c3d in ids and widgets.C3D_FROM_URL.get() != want_c3d:
    widgets.C3D_FROM_URL.set(want_c3d)
    widgets.LIB_C3D.set(want_c3d)
if widgets.LIB_C3D.get() not in ids:
    widgets.LIB_C3D.pop()
c3d_id = st.selectbox(
    "C3D file",
    ids,
    key=widgets.LIB_C3D.name,
    format_func=lambda k: (
        f"{k} ({int(files.set_index('c3d_id').loc[k, 'n_frames'])} frames, {(clips['c3d_id'] == k).sum()} clips)"
    ),
)
fr = files[files["c3d_id"] == c3d_id].iloc[0]
fps = float(fr["frame_rate_hz"])
n_frames = int(fr["n_frames"])
c = st.columns(4)
c[0].metric("Frames", n_frames)
c[1].metric("Rate", f"{fps:g} Hz")
c[2].metric("Length", f"{n_frames / fps:.1f} s")
c[3].metric("Markers", int(fr["n_markers"]))


@st.cache_data(show_spinner="Reading the C3D file...", max_entries=4)
def markers(root: str, c3d_id: str, sha: str):
    d, _ = load_markers(state.dataset(), c3d_id)
    return d


@st.cache_data(show_spinner="Solving the skeleton...", max_entries=4)
def skeleton(root: str, c3d_id: str, sha: str):
    from choreo.dataset.mocap import skeleton as sk

    m = load_skeleton(state.dataset(), c3d_id)
    return m.joint_centres_mm, m.joints, sk.bones(m), m.unsolved


try:
    d = markers(str(ds.root), c3d_id, str(fr["sha256"]))
except DatasetError as exc:
    st.error(plain(exc))
    st.stop()

tab = st.radio(
    "Show",
    ["Clips", "3D view", "Gap report", "Kinematic beats"],
    horizontal=True,
    key="lib_view",
    label_visibility="collapsed",
)

if tab == "Gap report":
    rec = gaps_table(ds, None, only_gaps=False)
    rec = rec[rec["c3d_id"] == c3d_id]
    if rec.empty:  # files stored before the mocap module recorded gaps: compute them from the markers
        rows = [
            {
                "marker": g.label,
                "n_missing_frames": g.n_missing_frames,
                "missing_share": g.missing_share,
                "n_gaps": g.n_gaps,
                "longest_gap_frames": g.longest_gap_frames,
            }
            for g in gap_report(d.positions_mm, d.labels)
        ]
        rec = pd.DataFrame(rows)
    else:
        rec = rec.rename(columns={"label": "marker"})[
            ["marker", "n_missing_frames", "missing_share", "n_gaps", "longest_gap_frames", "longest_gap_start_frame"]
        ]
    gappy = rec[rec["n_missing_frames"] > 0].sort_values("missing_share", ascending=False)
    if gappy.empty:
        st.success(f"No marker of {plain(c3d_id)} has a gap.")
    else:
        st.warning(f"{len(gappy)} of {len(rec)} markers have gaps.")
    st.dataframe(
        gappy if len(gappy) else rec,
        hide_index=True,
        width="stretch",
        key="gap_table",
        column_config={"missing_share": st.column_config.NumberColumn("missing", format="percent")},
    )

elif tab == "3D view":
    what = st.radio("Draw", ["skeleton", "markers"], horizontal=True, key="lib_draw")
    a, b = st.slider("Frames", 0, n_frames, (0, min(n_frames, int(10 * fps))), key="lib_range")
    if b <= a:
        st.info("Pick a range of at least one frame.")
    else:
        if what == "skeleton":
            try:
                pts, joints, bones, unsolved = skeleton(str(ds.root), c3d_id, str(fr["sha256"]))
                fig = animation_figure(
                    pts[a:b],
                    joints,
                    fps,
                    bones=bones,
                    first_frame=a,
                    max_frames=120,
                    title=plain_html(f"{c3d_id}: skeleton"),
                )
            except DatasetError as exc:
                st.error(plain(exc))
                fig = None
        else:
            fig = animation_figure(
                d.positions_mm[a:b],
                d.labels,
                fps,
                first_frame=a,
                max_frames=120,
                title=plain_html(f"{c3d_id}: markers"),
            )
        if fig is not None:
            fig.update_layout(height=600)
            st.plotly_chart(fit_3d(fig), width="stretch", key="lib_fig")

elif tab == "Kinematic beats":
    mine = clips[clips["c3d_id"] == c3d_id].sort_values("clip_id")
    if mine.empty:
        st.info("Define a clip of this file first; kinematic beats are found per clip.")
    else:
        if st.button(f"Detect kinematic beats of {len(mine)} clips", key="kin_detect", disabled=not can_edit):
            try:
                done, skipped = detect_kinematic_beats(ds, list(mine["clip_id"]), actor=state.actor())
            except DatasetError as exc:
                st.error(plain(exc))
            else:
                st.success(f"{len(done)} clips done" + (f"; skipped: {plain('; '.join(skipped))}" if skipped else ""))
                t = state.tables()
        ck = t["clip_kinematics"][t["clip_kinematics"]["clip_id"].isin(mine["clip_id"])]
        if ck.empty:
            st.caption("No kinematic beats detected yet.")
        else:
            st.dataframe(
                ck[
                    [
                        "clip_id",
                        "n_kinematic_beats",
                        "n_beats",
                        "kinematic_per_musical_beat",
                        "beat_hit_share",
                        "tolerance_s",
                        "method",
                    ]
                ],
                hide_index=True,
                width="stretch",
                key="kin_table",
                column_config={"beat_hit_share": st.column_config.NumberColumn("beats hit", format="percent")},
            )
            kb = t["kinematic_beats"][t["kinematic_beats"]["clip_id"].isin(mine["clip_id"])]
            st.dataframe(kb, hide_index=True, width="stretch", key="kin_beats")

else:
    mine = clips[clips["c3d_id"] == c3d_id].sort_values("start_frame")
    st.dataframe(
        mine[["clip_id", "cau", "start_frame", "end_frame", "n_beats"]],
        hide_index=True,
        width="stretch",
        key="clip_table",
    )
    NEW = "+ new clip"
    options = [NEW] + list(mine["clip_id"])
    if widgets.LIB_CLIP_NEXT.present:
        widgets.LIB_CLIP.set(widgets.LIB_CLIP_NEXT.pop())
    if widgets.LIB_CLIP.get() not in options:
        widgets.LIB_CLIP.pop()
    clip_id = st.selectbox("Clip", options, key=widgets.LIB_CLIP.name)
    caus = t["caus"][t["caus"]["kind"] == "motion"].sort_values("cau")
    if clip_id == NEW:
        cl = None
        a0, b0 = 0, min(n_frames, int(2 * fps))
    else:
        cl = mine[mine["clip_id"] == clip_id].iloc[0]
        a0, b0 = int(np.floor(float(cl["start_frame"]))), int(np.ceil(float(cl["end_frame"])))
    # Widgets keyed per clip so switching clips shows that clip's values.
    k = clip_id
    # The slider drags; the two fields take typed frames and their +/- (or arrow keys) move one frame at a time.
    frames, first, end = (
        widgets.CLIP_RANGE.of(c3d_id, k),
        widgets.CLIP_START.of(c3d_id, k),
        widgets.CLIP_END.of(c3d_id, k),
    )
    cau_field, seed_slot = widgets.CLIP_CAU.of(c3d_id, k), widgets.CLIP_SEED.of(c3d_id, k)

    def beats_field(cau: str) -> widgets.Slot[int]:  # the Beats field, one per CAU
        return widgets.CLIP_BEATS.of(c3d_id, k, cau)

    def _reseed() -> None:
        for slot in (frames, first, end, cau_field, seed_slot):
            slot.pop()
        widgets.CLIP_BEATS.drop(c3d_id, k)

    nominal_beats = caus.set_index("cau")["n_beats"]

    def _fields_of(v: ClipValues) -> tuple[tuple[int, int], str, int]:
        """What the range, CAU and Beats fields show when filled from ``v`` (as the widgets below are seeded)."""
        b = int(np.ceil(v.end_frame))
        nom = nominal_beats.get(v.cau)
        beats = v.n_beats if v.n_beats is not None else (int(nom) if pd.notna(nom) else 1)
        return (int(np.floor(v.start_frame)), min(b, n_frames)), v.cau, beats

    if cl is not None:
        now = ClipValues.of(cl)
        seed = seed_slot.get()
        if seed is not None and seed != now:  # another editor saved this clip since the fields were filled
            r0, cau0, beats0_ = _fields_of(seed)
            touched = (
                tuple(frames.get_or(r0)) != r0
                or cau_field.get_or(cau0) != cau0
                or beats_field(str(cau_field.get_or(cau0))).get_or(beats0_) != beats0_
            )
            if touched:  # the person's changes stay on screen; Save is refused until they take the clip's values
                st.warning(
                    f"Clip {plain(clip_id)} was changed by someone else since you opened it: it is now {plain(now)} "
                    f"(you opened {plain(seed)}). Your changes are still in the fields; saving them would undo the "
                    "other edit, so Save is refused until you load its values.",
                    icon=":material/front_hand:",
                )
                st.button("Load its values", key="clip_reload", on_click=_reseed)
            else:
                _reseed()
                st.info(
                    f"Clip {plain(clip_id)} was changed by someone else: the fields show it as it is now "
                    f"({plain(now)})."
                )
        seed_slot.setdefault(now)
    span = frames.setdefault((a0, min(b0, n_frames)))
    first.setdefault(span[0])
    end.setdefault(span[1])

    def _from_slider() -> None:
        lo, hi = frames.get()
        first.set(lo)
        end.set(hi)

    def _from_fields() -> None:
        frames.set(tuple(sorted((int(first.get()), int(end.get())))))

    a, b = st.slider("Frame range [start, end)", 0, n_frames, key=frames.name, on_change=_from_slider)
    f1, f2, _ = st.columns([1, 1, 2])
    f1.number_input("start frame", 0, n_frames, step=1, key=first.name, on_change=_from_fields)
    f2.number_input("end frame (excluded)", 0, n_frames, step=1, key=end.name, on_change=_from_fields)
    c1, c2, c3 = st.columns(3)
    cau_list = list(caus["cau"])
    cau_default = cau_list.index(str(cl["cau"])) if cl is not None and str(cl["cau"]) in cau_list else 0
    cau = c1.selectbox("CAU", cau_list, index=cau_default, key=cau_field.name)
    nominal = caus.set_index("cau")["n_beats"].get(cau)
    beats0 = (
        int(cl["n_beats"]) if cl is not None and pd.notna(cl["n_beats"]) else (int(nominal) if pd.notna(nominal) else 1)
    )
    n_beats = c2.number_input("Beats", 1, 64, beats0, key=beats_field(cau).name)
    new_id = c3.text_input(
        "Clip id",
        value=f"{cau}@{c3d_id}" if cl is None else clip_id,
        key=f"clip_id:{c3d_id}:{k}:{cau}",
        disabled=cl is not None,
    )
    st.caption(
        f"frames {a}-{b} = {(b - a) / fps:.2f} s; {n_beats} beats here means "
        f"{implied_tempo_bpm(n_beats, max((b - a) / fps, 1e-9)):.1f} bpm at capture"
    )
    if b > a and st.toggle("Live preview", value=True, key="clip_live"):
        try:
            pts, joints, bones, _ = skeleton(str(ds.root), c3d_id, str(fr["sha256"]))
            fig = animation_figure(
                pts[a:b],
                joints,
                fps,
                bones=bones,
                first_frame=a,
                max_frames=60,
                title=plain_html(f"{cau}: frames {a}-{b}"),
            )
        except DatasetError:
            fig = animation_figure(
                d.positions_mm[a:b],
                d.labels,
                fps,
                first_frame=a,
                max_frames=60,
                title=plain_html(f"{cau}: markers {a}-{b}"),
            )
        fig.update_layout(height=420, margin=dict(l=0, r=0, t=40, b=0))
        st.plotly_chart(fit_3d(fig), width="stretch", key="clip_live_fig")
    s1, s2 = st.columns(2)
    if s1.button(
        "Save clip" if cl is not None else "Define clip",
        type="primary",
        key="clip_save",
        disabled=not can_edit or b <= a,
    ):
        try:
            if cl is None:
                got = add_clip(ds, new_id.strip(), cau, c3d_id, float(a), float(b), int(n_beats), actor=state.actor())
            else:
                # Keep fractional frames of an imported clip unless its range was moved.
                same = (a, b) == (a0, b0)
                got = edit_clip(
                    ds,
                    clip_id,
                    cau=cau,
                    start_frame=None if same else float(a),
                    end_frame=None if same else float(b),
                    n_beats=int(n_beats),
                    expected=seed_slot.get(),
                    actor=state.actor(),
                )
        except DatasetError as exc:
            st.error(plain(exc))
        else:
            widgets.CLIP_SEED.of(c3d_id, got.clip_id).set(
                ClipValues(got.cau, got.start_frame, got.end_frame, got.n_beats)
            )
            widgets.LIB_MSG.set(
                f"saved clip {got.clip_id}: {got.cau}, frames {got.start_frame:g}-{got.end_frame:g}, {got.n_beats} "
                "beats"
            )
            widgets.LIB_CLIP_NEXT.set(got.clip_id)
            st.rerun()
    if cl is not None and s2.button("Delete clip", key="clip_delete", disabled=not can_edit):
        try:
            delete_clip(ds, clip_id, actor=state.actor())
        except DatasetError as exc:
            st.error(plain(exc))
        else:
            widgets.LIB_MSG.set(f"deleted clip {clip_id}")
            widgets.LIB_CLIP_NEXT.set(NEW)
            st.rerun()
    if msg := widgets.LIB_MSG.pop():
        st.success(plain(msg))
