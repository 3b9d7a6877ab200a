"""Library: upload C3D files, look at markers and skeleton in 3D, the gap report, define and edit clips, kinematic
beats."""

import numpy as np
import pandas as pd
import streamlit as st

from choreo.annotator import state
from choreo.annotator.uploads import MAX_UPLOAD_C3D_BYTES, DuplicateUpload, add_c3d_upload
from choreo.annotator.views import fit_3d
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
        for up in ups or []:
            try:
                res = add_c3d_upload(ds, up.name, up.getvalue())
            except DuplicateUpload as exc:
                st.warning(f"{exc}: it is shown below.")
                st.session_state["lib_c3d"] = exc.existing
            except DatasetError as exc:
                st.error(f"{up.name}: not added: {exc}")
            else:
                st.success(
                    f"{up.name}: {res.status} as {res.c3d_id} ({res.n_frames} frames, {res.n_markers} markers at "
                    f"{res.frame_rate_hz:g} Hz, "
                    f"{res.markers_with_gaps} markers with gaps)"
                )
                st.session_state["lib_c3d"] = res.c3d_id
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
if want_clip in set(clips["clip_id"]) and st.session_state.get("_clip_from_url") != want_clip:
    st.session_state["_clip_from_url"] = want_clip
    st.session_state["lib_c3d"] = str(clips.set_index("clip_id").loc[want_clip, "c3d_id"])
    st.session_state["lib_clip"] = want_clip
elif want_c3d in ids and st.session_state.get("_c3d_from_url") != want_c3d:
    st.session_state["_c3d_from_url"] = want_c3d
    st.session_state["lib_c3d"] = want_c3d
if st.session_state.get("lib_c3d") not in ids:
    st.session_state.pop("lib_c3d", None)
c3d_id = st.selectbox(
    "C3D file",
    ids,
    key="lib_c3d",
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
    st.error(str(exc))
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
        st.success(f"No marker of {c3d_id} has a gap.")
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
                    pts[a:b], joints, fps, bones=bones, first_frame=a, max_frames=120, title=f"{c3d_id}: skeleton"
                )
            except DatasetError as exc:
                st.error(str(exc))
                fig = None
        else:
            fig = animation_figure(
                d.positions_mm[a:b], d.labels, fps, first_frame=a, max_frames=120, title=f"{c3d_id}: markers"
            )
        if fig is not None:
            fig.update_layout(height=600)
            st.plotly_chart(fit_3d(fig), width="stretch", key="lib_fig")

elif tab == "Kinematic beats":
    mine = clips[clips["c3d_id"] == c3d_id].sort_values("clip_id")
    if mine.empty:
        st.info("Define a clip of this file first; kinematic beats are found per clip.")
    else:
        if st.button(f"Detect kinematic beats of {len(mine)} clips", key="kin_detect", disabled=not who):
            try:
                done, skipped = detect_kinematic_beats(ds, list(mine["clip_id"]))
            except DatasetError as exc:
                st.error(str(exc))
            else:
                st.success(f"{len(done)} clips done" + (f"; skipped: {'; '.join(skipped)}" if skipped else ""))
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
    if "_lib_clip_next" in st.session_state:
        st.session_state["lib_clip"] = st.session_state.pop("_lib_clip_next")
    if st.session_state.get("lib_clip") not in options:
        st.session_state.pop("lib_clip", None)
    clip_id = st.selectbox("Clip", options, key="lib_clip")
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
    sk = f"clip_range:{c3d_id}:{k}"
    ss = st.session_state
    ck, bk = f"clip_cau:{c3d_id}:{k}", f"clip_beats:{c3d_id}:{k}:"  # the CAU field; the Beats field, per CAU
    seed_key = f"clip_seed:{c3d_id}:{k}"  # the clip as the fields were filled from it

    def _reseed() -> None:
        for key_ in [sk, sk + ":a", sk + ":b", ck, seed_key] + [x for x in ss if str(x).startswith(bk)]:
            ss.pop(key_, None)

    nominal_beats = caus.set_index("cau")["n_beats"]

    def _fields_of(v: ClipValues) -> tuple[tuple[int, int], str, int]:
        """What the range, CAU and Beats fields show when filled from ``v`` (as the widgets below are seeded)."""
        b = int(np.ceil(v.end_frame))
        nom = nominal_beats.get(v.cau)
        beats = v.n_beats if v.n_beats is not None else (int(nom) if pd.notna(nom) else 1)
        return (int(np.floor(v.start_frame)), min(b, n_frames)), v.cau, beats

    if cl is not None:
        now = ClipValues.of(cl)
        seed = ss.get(seed_key)
        if seed is not None and seed != now:  # another editor saved this clip since the fields were filled
            r0, cau0, beats0_ = _fields_of(seed)
            touched = (
                tuple(ss.get(sk, r0)) != r0
                or ss.get(ck, cau0) != cau0
                or ss.get(bk + str(ss.get(ck, cau0)), beats0_) != beats0_
            )
            if touched:  # the person's changes stay on screen; Save is refused until they take the clip's values
                st.warning(
                    f"Clip {clip_id} was changed by someone else since you opened it: it is now {now} "
                    f"(you opened {seed}). Your changes are still in the fields; saving them would undo the other "
                    "edit, so Save is refused until you load its values.",
                    icon="✋",
                )
                st.button("Load its values", key="clip_reload", on_click=_reseed)
            else:
                _reseed()
                st.info(f"Clip {clip_id} was changed by someone else: the fields show it as it is now ({now}).")
        ss.setdefault(seed_key, now)
    ss.setdefault(sk, (a0, min(b0, n_frames)))
    ss.setdefault(sk + ":a", ss[sk][0])
    ss.setdefault(sk + ":b", ss[sk][1])

    def _from_slider() -> None:
        ss[sk + ":a"], ss[sk + ":b"] = ss[sk]

    def _from_fields() -> None:
        lo, hi = sorted((int(ss[sk + ":a"]), int(ss[sk + ":b"])))
        ss[sk] = (lo, hi)

    a, b = st.slider("Frame range [start, end)", 0, n_frames, key=sk, on_change=_from_slider)
    f1, f2, _ = st.columns([1, 1, 2])
    f1.number_input("start frame", 0, n_frames, step=1, key=sk + ":a", on_change=_from_fields)
    f2.number_input("end frame (excluded)", 0, n_frames, step=1, key=sk + ":b", on_change=_from_fields)
    c1, c2, c3 = st.columns(3)
    cau_list = list(caus["cau"])
    cau_default = cau_list.index(str(cl["cau"])) if cl is not None and str(cl["cau"]) in cau_list else 0
    cau = c1.selectbox("CAU", cau_list, index=cau_default, key=ck)
    nominal = caus.set_index("cau")["n_beats"].get(cau)
    beats0 = (
        int(cl["n_beats"]) if cl is not None and pd.notna(cl["n_beats"]) else (int(nominal) if pd.notna(nominal) else 1)
    )
    n_beats = c2.number_input("Beats", 1, 64, beats0, key=bk + cau)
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
                pts[a:b], joints, fps, bones=bones, first_frame=a, max_frames=60, title=f"{cau}: frames {a}-{b}"
            )
        except DatasetError:
            fig = animation_figure(
                d.positions_mm[a:b], d.labels, fps, first_frame=a, max_frames=60, title=f"{cau}: markers {a}-{b}"
            )
        fig.update_layout(height=420, margin=dict(l=0, r=0, t=40, b=0))
        st.plotly_chart(fit_3d(fig), width="stretch", key="clip_live_fig")
    s1, s2 = st.columns(2)
    if s1.button(
        "Save clip" if cl is not None else "Define clip", type="primary", key="clip_save", disabled=not who or b <= a
    ):
        try:
            if cl is None:
                got = add_clip(ds, new_id.strip(), cau, c3d_id, float(a), float(b), int(n_beats))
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
                    expected=ss[seed_key],
                )
        except DatasetError as exc:
            st.error(str(exc))
        else:
            ss[f"clip_seed:{c3d_id}:{got.clip_id}"] = ClipValues(got.cau, got.start_frame, got.end_frame, got.n_beats)
            st.session_state["_lib_msg"] = (
                f"saved clip {got.clip_id}: {got.cau}, frames {got.start_frame:g}-{got.end_frame:g}, {got.n_beats} "
                "beats"
            )
            st.session_state["_lib_clip_next"] = got.clip_id
            st.rerun()
    if cl is not None and s2.button("Delete clip", key="clip_delete", disabled=not who):
        try:
            delete_clip(ds, clip_id)
        except DatasetError as exc:
            st.error(str(exc))
        else:
            st.session_state["_lib_msg"] = f"deleted clip {clip_id}"
            st.session_state["_lib_clip_next"] = NEW
            st.rerun()
    if msg := st.session_state.pop("_lib_msg", None):
        st.success(msg)
