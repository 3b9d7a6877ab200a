"""Import and 'choreo mocap add' read C3D files with one reader, so they agree on every file."""

from __future__ import annotations

import shutil
import struct

import numpy as np

from choreo.cli import main
from choreo.dataset.mocap.io import read_c3d, write_c3d
from choreo.dataset.store import Dataset


def _optotrak_like(path):
    """29 frames whose header claims frames 1-1149 (POINT:FRAMES says 29, as ezc3d reads it)."""
    pos = np.random.default_rng(0).normal(size=(29, 3, 3)) * 100 + 500
    write_c3d(path, ["A", "B", "C"], pos, 100.0)
    b = bytearray(path.read_bytes())
    b[6:10] = struct.pack("<2H", 1, 1149)
    path.write_bytes(bytes(b))
    return path


def test_header_and_parameters_disagree_the_parameter_wins_and_is_reported(tmp_path, demo, capsys):
    p = _optotrak_like(tmp_path / "opto.c3d")
    d = read_c3d(p)
    assert d.n_frames == 29
    assert d.notes == (
        "opto.c3d: the header's frame range 1-1149 (1149 frames) disagrees with POINT:FRAMES (29); the parameter "
        "section is used",
    )
    assert main(["mocap", "add", str(demo.root), str(p)]) == 0
    out = capsys.readouterr()
    assert (
        "choreo: note: opto.c3d: the header's frame range 1-1149" in out.err and "note:" not in out.out
    )  # notes go to stderr


def test_import_and_mocap_add_agree_on_truncated_copies(mini, tmp_path, capsys):
    """The same 16 truncated copies through both paths: the same verdict for each."""
    good = (mini / "raw_c3d" / "mm_tg_02_1.c3d").read_bytes()
    ds_path = tmp_path / "ds"
    assert main(["import-choreonet", str(mini), str(ds_path), "--no-decode"]) == 0
    verdicts = []
    for k in range(16):
        cut = max(1, int(len(good) * (k + 0.5) / 16))
        rel = tmp_path / f"rel{k}"
        shutil.copytree(mini, rel)
        (rel / "raw_c3d" / "cut.c3d").write_bytes(good[:cut])
        rc_import = main(["import-choreonet", str(rel), str(tmp_path / f"ds{k}"), "--no-decode"])
        rc_add = main(["mocap", "add", str(ds_path), str(rel / "raw_c3d" / "cut.c3d"), "--id", f"cut{k}"])
        verdicts.append((cut, rc_import, rc_add))
    capsys.readouterr()
    assert all(a == b for _, a, b in verdicts), verdicts
    assert all(a == 2 for _, a, _ in verdicts), verdicts  # every truncated copy is refused, never stored with 0 frames


def test_after_an_import_mocap_gaps_reports_the_imported_files(mini, tmp_path, capsys):
    ds_path = tmp_path / "ds"
    assert main(["import-choreonet", str(mini), str(ds_path), "--no-decode"]) == 0
    capsys.readouterr()
    assert main(["mocap", "gaps", str(ds_path)]) == 0
    out = capsys.readouterr().out
    assert "no marker has gaps" not in out
    assert "mm_tg_03_1     RTHI   missing   5.40% (31 frames) in 1 gaps, longest 31 at frames [502, 533)" in out
    markers = Dataset.open(ds_path).read("c3d_markers")
    assert set(markers["c3d_id"]) == {"mm_tg_02_1", "mm_tg_03_1"} and len(markers) == 82


def test_validate_rereads_stored_c3d_files(mini, tmp_path, capsys):
    ds_path = tmp_path / "ds"
    assert main(["import-choreonet", str(mini), str(ds_path), "--no-decode"]) == 0
    ds = Dataset.open(ds_path)
    row = ds.read("c3d_files").set_index("c3d_id").loc["mm_tg_02_1"]
    p = ds.resolve(row["path"])
    data = p.read_bytes()
    p.chmod(0o644)
    p.write_bytes(data[: len(data) // 3])
    capsys.readouterr()
    assert main(["validate", str(ds_path)]) == 1
    out = capsys.readouterr().out
    assert "file.c3d_unreadable" in out and "truncated" in out
    p.unlink()
    assert main(["validate", str(ds_path)]) == 1
    out = capsys.readouterr().out
    assert "ERROR   file.deleted" in out and "c3d_files[mm_tg_02_1]" in out
