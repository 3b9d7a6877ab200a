"""C3D reading (gap encodings, units, prefixes, bad files), C3D and BVH round trips."""

from __future__ import annotations

import struct
from pathlib import Path

import ezc3d
import mocap_synth as synth
import numpy as np
import pytest

from choreo.dataset.mocap import bvh
from choreo.dataset.mocap import skeleton as sk
from choreo.dataset.mocap.io import (
    MocapError,
    bvh_text,
    parse_bvh,
    read_bvh,
    read_c3d,
    split_label,
    write_bvh,
    write_c3d,
)


def raw_c3d(path: Path, xyz: np.ndarray, labels, *, rate=100.0, units="mm", residuals=None) -> Path:
    """Write points (3, n_markers, n_frames) with ezc3d, as a vendor would (no cleaning)."""
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    pts = np.ones((4, xyz.shape[1], xyz.shape[2]))
    pts[:3] = xyz
    c["data"]["points"] = pts
    if residuals is not None:
        c["data"]["meta_points"]["residuals"] = residuals
    c.write(str(path))
    return path


def test_gap_encodings_all_become_nan(tmp_path):
    xyz = np.full((3, 3, 10), 100.0)
    xyz[:, 0, 2] = np.nan  # NaN
    xyz[:, 1, 4:6] = 0.0  # exactly (0, 0, 0)
    res = np.zeros((1, 3, 10))
    res[0, 2, 7] = -1.0  # negative residual: the C3D standard's invalid flag
    d = read_c3d(raw_c3d(tmp_path / "g.c3d", xyz, ["s:A", "s:B", "s:C"], residuals=res))
    missing = np.isnan(d.positions_mm).any(axis=2)  # (n_frames, n_markers)
    assert missing.sum() == 4
    assert missing[2, 0] and missing[4, 1] and missing[5, 1] and missing[7, 2]


def test_units_in_metres_are_normalised_to_mm(tmp_path):
    xyz = np.full((3, 1, 4), 1.5)
    d = read_c3d(raw_c3d(tmp_path / "m.c3d", xyz, ["A"], units="m"))
    assert d.units == "m"
    np.testing.assert_allclose(d.positions_mm, 1500.0, rtol=1e-6)


@pytest.mark.parametrize(
    "raw,expected",
    [
        ("vskvskok2:LFHD", ("vskvskok2", "LFHD")),
        ("vskvsk:LFHD", ("vskvsk", "LFHD")),
        ("LFHD", (None, "LFHD")),
        (" RFIN ", (None, "RFIN")),
    ],
)
def test_subject_prefixes(raw, expected):
    assert split_label(raw) == expected


def test_prefixed_labels_and_subject(tmp_path):
    d = read_c3d(raw_c3d(tmp_path / "p.c3d", np.ones((3, 2, 3)), ["vskvsk2:LFHD", "vskvsk2:RFHD"]))
    assert d.labels == ("LFHD", "RFHD") and d.subject == "vskvsk2"


def test_bad_files_are_refused_naming_the_file(tmp_path, release):
    text = tmp_path / "notes.c3d"
    text.write_text("not motion capture")
    with pytest.raises(MocapError, match="notes.c3d: not a C3D file"):
        read_c3d(text)
    cut = tmp_path / "cut.c3d"
    cut.write_bytes((release / "raw_c3d" / "ll_qq_03_3.c3d").read_bytes()[:100_000])
    with pytest.raises(MocapError, match="cut.c3d: truncated: it declares 379 frames"):
        read_c3d(cut)
    with pytest.raises(MocapError, match="no such file"):
        read_c3d(tmp_path / "absent.c3d")


def test_all_missing_markers_are_refused(tmp_path):
    p = raw_c3d(tmp_path / "empty.c3d", np.zeros((3, 2, 5)), ["A", "B"])
    with pytest.raises(MocapError, match="empty.c3d: every marker is missing in every one of its 5 frames"):
        read_c3d(p)


def test_zero_frame_rate_is_refused(tmp_path):
    # ezc3d refuses to write a rate of 0, so patch it in: the header's rate (bytes 20-23)
    # and POINT:RATE (and ezc3d's own copies) hold the float 123.0; nothing else does.
    p = raw_c3d(tmp_path / "rate0.c3d", np.ones((3, 1, 5)), ["A"], rate=123.0)
    data = p.read_bytes()
    assert data.count(struct.pack("<f", 123.0)) >= 2
    p.write_bytes(data.replace(struct.pack("<f", 123.0), struct.pack("<f", 0.0)))
    with pytest.raises(MocapError, match="rate0.c3d: point frame rate is 0 Hz"):
        read_c3d(p)


def test_zero_frames_are_refused(tmp_path):
    # ezc3d cannot write an empty take: write one, then empty the header's frame range
    # (word 5, last frame = 0 < first frame = 1) and cut the data away.
    p = raw_c3d(tmp_path / "none.c3d", np.ones((3, 1, 5)), ["A"])
    b = bytearray(p.read_bytes())
    b[8:10] = struct.pack("<H", 0)
    data_start = struct.unpack("<H", b[16:18])[0]
    p.write_bytes(bytes(b[: (data_start - 1) * 512]))
    with pytest.raises(MocapError, match="none.c3d: holds no frames"):
        read_c3d(p)


def test_c3d_round_trip_through_ezc3d(tmp_path):
    rng = np.random.default_rng(0)
    pts = rng.normal(500, 100, (30, 4, 3))  # (n_frames, n_points, 3) [mm]
    pts[3, 1] = np.nan
    write_c3d(tmp_path / "out.c3d", ["A", "B", "C", "D"], pts, 80.0)
    c = ezc3d.c3d(str(tmp_path / "out.c3d"))
    assert list(c["parameters"]["POINT"]["LABELS"]["value"]) == ["A", "B", "C", "D"]
    assert float(c["parameters"]["POINT"]["RATE"]["value"][0]) == 80.0
    back = c["data"]["points"][:3].transpose(2, 1, 0)
    ok = np.isfinite(pts).all(axis=2)
    np.testing.assert_allclose(back[ok], pts[ok], atol=1e-3)
    assert c["data"]["meta_points"]["residuals"][0, 1, 3] < 0 and np.isnan(back[3, 1]).all()
    np.testing.assert_allclose(
        np.nan_to_num(read_c3d(tmp_path / "out.c3d").positions_mm), np.nan_to_num(pts), atol=1e-3
    )


def test_bvh_round_trip_through_the_parser(tmp_path):
    q = synth.random_rotations(60, seed=7)
    markers, truth = synth.markers(q)
    m = sk.solve(markers, 80.0)
    b = bvh.to_bvh(m, unit_per_mm=0.1)
    write_bvh(tmp_path / "m.bvh", b)
    back = read_bvh(tmp_path / "m.bvh")
    text = (tmp_path / "m.bvh").read_text()
    assert "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" in text
    assert "Frame Time: 0.01250000" in text and "Frames: 60" in text
    assert back.names == b.names and back.parents == b.parents and back.channels == b.channels
    np.testing.assert_allclose(back.offsets, b.offsets, atol=1e-5)
    # Joint positions from the parsed channels (read in file order) equal FK of the solve, in lab mm.
    pos_lab = bvh.bvh_positions(back) * 10.0 @ bvh.LAB_TO_BVH
    fk = sk.forward_kinematics(m.parents, m.offsets_mm, m.local_quat, m.root_position_mm)
    np.testing.assert_allclose(pos_lab, fk, atol=0.01)


def test_bvh_parser_rejects_malformed_text():
    with pytest.raises(MocapError, match="expected 'HIERARCHY'"):
        parse_bvh("MOTION", "x.bvh")
    good = bvh_text(bvh.to_bvh(sk.solve(synth.markers(synth.random_rotations(2))[0], 80.0)))
    with pytest.raises(MocapError, match="values, expected 2 frames"):
        parse_bvh(good.rsplit("\n", 2)[0], "short.bvh")
