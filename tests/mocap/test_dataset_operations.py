"""Dataset operations on real release files: ingest, clips, stored skeletons, kinematic beats, exports, CLI."""

from __future__ import annotations

import json

import ezc3d
import numpy as np
import pytest

from choreo.cli import main
from choreo.dataset.mocap import skeleton as sk
from choreo.dataset.mocap.clip_beats import detect_kinematic_beats
from choreo.dataset.mocap.clips import ClipValues, add_clip, delete_clip, edit_clip
from choreo.dataset.mocap.export import export_bvh, export_c3d, plot
from choreo.dataset.mocap.ingest import add_c3d_files
from choreo.dataset.mocap.io import MocapError, read_bvh
from choreo.dataset.mocap.skeleton_store import load_skeleton, solve_skeletons
from choreo.dataset.store import ConflictError, Dataset

FILES = (
    "22",
    "mm_tg_03_1",
    "ll_qq_03_3",
)  # no RFIN; real gaps incl. (0,0,0); header first frame 86 (ezc3d, 0-based: 85)


@pytest.fixture
def mocap_ds(demo, release) -> Dataset:
    add_c3d_files(demo, [release / "raw_c3d" / f"{f}.c3d" for f in FILES])
    return demo


def test_ingest_records_files_and_marker_gaps(mocap_ds, release):
    t = mocap_ds.read_tables(["c3d_files", "c3d_markers"])
    f = t["c3d_files"].set_index("c3d_id")
    assert f.loc["22", "n_markers"] == 40 and f.loc["22", "n_frames"] == 3482 and f.loc["22", "frame_rate_hz"] == 80.0
    assert f.loc["ll_qq_03_3", "first_frame"] == 85 and f.loc["ll_qq_03_3", "n_frames"] == 379
    assert mocap_ds.resolve(f.loc["22", "path"]).exists() and f.loc["22", "path"] == f"c3d/{f.loc['22', 'sha256']}.c3d"
    m = t["c3d_markers"]
    assert set(m[m["c3d_id"] == "22"]["label"]) == set(sk.PLUG_IN_GAIT_ROLES) - {"RFIN"}
    assert set(m["subject"].dropna()) == {"vskvsk2", "vskvsk"}
    rthi = m[(m["c3d_id"] == "mm_tg_03_1") & (m["label"] == "RTHI")].iloc[0]
    assert (rthi["n_missing_frames"], rthi["longest_gap_frames"], rthi["longest_gap_start_frame"]) == (31, 31, 502)
    again = add_c3d_files(mocap_ds, [release / "raw_c3d" / "22.c3d"])
    assert again[0].status == "unchanged"


def test_bad_file_writes_nothing(demo, release, tmp_path):
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(b"\x02\x50" + b"\x00" * 100)
    before = demo.manifest().revision
    with pytest.raises(MocapError, match="bad.c3d"):
        add_c3d_files(demo, [release / "raw_c3d" / "22.c3d", bad])
    assert demo.manifest().revision == before
    assert "22" not in set(demo.read("c3d_files")["c3d_id"])


def test_clip_add_edit_delete_keeps_fractional_frames(mocap_ds):
    add_clip(mocap_ds, "W-1-1@22", "W-1-1", "22", 1205.2, 1284.0, 2)
    c = mocap_ds.read("clips").set_index("clip_id").loc["W-1-1@22"]
    assert c["start_frame"] == 1205.2 and c["end_frame"] == 1284.0 and c["frame_rate_hz"] == 80.0
    edit_clip(mocap_ds, "W-1-1@22", end_frame=1285.6, n_beats=3)
    c = mocap_ds.read("clips").set_index("clip_id").loc["W-1-1@22"]
    assert c["end_frame"] == 1285.6 and c["n_beats"] == 3 and c["start_frame"] == 1205.2
    with pytest.raises(MocapError, match=r"not inside 22's 3482 frames"):
        edit_clip(mocap_ds, "W-1-1@22", end_frame=3482.5)
    with pytest.raises(MocapError, match="not inside"):
        add_clip(mocap_ds, "x", "W-1-1", "22", 10.0, 5.0, 1)
    with pytest.raises(MocapError, match="CAU 'Z-9-9' is not in the library"):
        add_clip(mocap_ds, "y", "Z-9-9", "22", 1.0, 5.0, 1)
    delete_clip(mocap_ds, "W-1-1@22")
    assert "W-1-1@22" not in set(mocap_ds.read("clips")["clip_id"])
    with pytest.raises(MocapError, match="no clip"):
        delete_clip(mocap_ds, "W-1-1@22")


def test_skeleton_is_stored_reused_and_recomputed(mocap_ds):
    first = solve_skeletons(mocap_ds, ["22", "mm_tg_03_1"])
    assert [r.status for r in first] == ["solved", "solved"]
    r22 = first[0]
    assert r22.fk_mean_error_mm < 40 and r22.fk_p95_error_mm < 100
    assert any("RWrist" in u and "RFIN" in u and u.startswith("22.c3d") for u in r22.unsolved)
    s = mocap_ds.read("skeletons")
    assert len(s) == 2 and s["path"].str.startswith("skeleton/").all()
    bones = mocap_ds.read("skeleton_bones")
    thigh = bones[(bones["c3d_id"] == "22") & (bones["joint"] == "LKnee")].iloc[0]
    assert 300 < thigh["length_mm"] < 500
    assert [r.status for r in solve_skeletons(mocap_ds, ["22"])] == ["up to date"]
    other = sk.SolveSettings(knee_width_mm=110.0)
    assert [r.status for r in solve_skeletons(mocap_ds, ["22"], other)] == ["solved"]
    assert len(mocap_ds.read("skeletons")) == 3
    stored = load_skeleton(mocap_ds, "22")
    assert stored.n_frames == 3482 and np.isnan(stored.local_quat[:, stored.joints.index("RWrist")]).all()


def test_kinematic_beats_are_stored_per_clip(mocap_ds):
    add_clip(mocap_ds, "T-1-1@mm", "W-1-1", "mm_tg_03_1", 80.0, 400.0, 8)
    res, skipped = detect_kinematic_beats(mocap_ds, ["T-1-1@mm"])
    assert res[0].n_kinematic_beats > 0 and skipped == []
    kb = mocap_ds.read("kinematic_beats")
    assert (kb["clip_id"] == "T-1-1@mm").sum() == res[0].n_kinematic_beats
    assert ((kb["frame"] >= 80.0) & (kb["frame"] < 400.0)).all()
    ck = mocap_ds.read("clip_kinematics").set_index("clip_id").loc["T-1-1@mm"]
    assert ck["n_beats"] == 8 and ck["method"].startswith("speed-minima/1")
    seen = ClipValues.of(mocap_ds.read("clips").set_index("clip_id").loc["T-1-1@mm"])
    edit_clip(mocap_ds, "T-1-1@mm", cau="W-1-1", n_beats=8, expected=seen)  # a save that changes nothing of them
    assert (mocap_ds.read("kinematic_beats")["clip_id"] == "T-1-1@mm").sum() == res[0].n_kinematic_beats
    edit_clip(mocap_ds, "T-1-1@mm", start_frame=90.0)  # new range: stale beats dropped
    assert "T-1-1@mm" not in set(mocap_ds.read("kinematic_beats")["clip_id"])
    revision = mocap_ds.manifest().revision
    with pytest.raises(ConflictError, match=r"it is now W-1-1, frames 90-400, 8 beats, not W-1-1, frames 80-400"):
        edit_clip(mocap_ds, "T-1-1@mm", n_beats=4, expected=seen)  # what the editor saw is no longer there
    assert mocap_ds.manifest().revision == revision


def test_exports_bvh_c3d_and_plot(mocap_ds, tmp_path):
    add_clip(mocap_ds, "c", "W-1-1", "22", 100.5, 300.0, 4)
    n, unsolved = export_bvh(mocap_ds, "c", tmp_path / "c.bvh")
    b = read_bvh(tmp_path / "c.bvh")
    assert n == b.motion.shape[0] == 199 and b.frame_time_s == pytest.approx(1 / 80)
    assert np.isfinite(b.motion).all()
    assert export_c3d(mocap_ds, "c", tmp_path / "j.c3d", what="joints") == 199
    c = ezc3d.c3d(str(tmp_path / "j.c3d"))
    assert list(c["parameters"]["POINT"]["LABELS"]["value"]) == list(sk.JOINT_NAMES)
    assert plot(mocap_ds, "c", tmp_path / "c.html", what="skeleton", max_frames=20) <= 20
    html = (tmp_path / "c.html").read_text()
    assert "sliders" in html and "Scatter3d".lower() in html.lower()


def run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_exit_codes(mocap_ds, release, tmp_path, capsys):
    ds = str(mocap_ds.root)
    assert run(["mocap", "gaps", ds, "mm_tg_03_1"], capsys)[0] == 0
    code, out, _ = run(
        [
            "mocap",
            "clip",
            "add",
            ds,
            "k",
            "--cau",
            "W-1-1",
            "--c3d",
            "22",
            "--start-frame",
            "1205.2",
            "--end-frame",
            "1300",
            "--beats",
            "2",
        ],
        capsys,
    )
    assert code == 0 and "1205.2" in out
    code, _, err = run(
        [
            "mocap",
            "clip",
            "add",
            ds,
            "k2",
            "--cau",
            "W-1-1",
            "--c3d",
            "22",
            "--start-frame",
            "3000",
            "--end-frame",
            "4000",
        ],
        capsys,
    )
    assert code == 2 and "not inside 22's 3482 frames" in err and "Traceback" not in err
    bad = tmp_path / "bad.c3d"
    bad.write_text("hello")
    code, _, err = run(["mocap", "add", ds, str(bad)], capsys)
    assert code == 2 and "bad.c3d: not a C3D file" in err
    mapping = tmp_path / "map.json"
    mapping.write_text(json.dumps({"LFHD": "NOPE"}))
    code, _, err = run(["mocap", "skeleton", ds, "22", "--mapping", str(mapping)], capsys)
    assert code == 2 and "NOPE" in err
    code, out, err = run(["mocap", "export-bvh", ds, "k", str(tmp_path / "k.bvh")], capsys)
    assert code == 0 and (tmp_path / "k.bvh").exists() and "wrote 94 frames" in out
    assert "choreo: warning: not solved" in err and "RFIN" in err and "RFIN" not in out  # warnings on stderr
    assert run(["mocap", "export-bvh", ds, "nothing", str(tmp_path / "n.bvh")], capsys)[0] == 2
    assert run(["mocap", "plot", ds, "k", "-o", str(tmp_path / "k.html"), "--max-frames", "5"], capsys)[0] == 0
