"""Export never writes outside its folder, whatever the tables hold (names from data are checked first)."""

from __future__ import annotations

from pathlib import Path

import pytest
from tamper import files_under, tamper_table

from choreo.cli import main
from choreo.dataset.recipes.choreonet import export_release
from choreo.dataset.store import DatasetError


def _set(column, value, row=0, **more):
    def edit(df):
        df = df.copy()
        for c, v in {column: value, **more}.items():
            df[c] = df[c].astype(object)
            df.loc[row, c] = v
        return df

    return edit


@pytest.mark.parametrize(
    "table,column,value",
    [
        ("c3d_files", "c3d_id", "../../../escaped"),
        ("c3d_files", "c3d_id", "/tmp/escaped-abs"),
        ("c3d_files", "c3d_id", "sub/dir"),
        ("c3d_files", "c3d_id", ".hidden"),
        ("c3d_files", "c3d_id", "esc\x1b[2Jape"),
        ("tracks", "dance_type", "../../x"),  # the track is exported as music/<type>/<id>.wav
        ("choreographies", "dance_type", "../../../x"),
        ("clips", "c3d_id", "../x"),
        ("clips", "cau", "W-1-1,evil\r\nrow"),
    ],
)
def test_export_refuses_names_that_leave_the_folder(demo, tmp_path, capsys, table, column, value):
    more = {"release_dance_id": 7} if table == "tracks" else {}
    tamper_table(demo, table, _set(column, value, **more))
    before = files_under(tmp_path)
    out = tmp_path / "out" / "release"
    rc = main(["export-choreonet", str(demo.root), str(out)])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "nothing was written" in err or "cannot be used as a file name" in err
    assert "\x1b" not in err  # control characters from data are escaped
    assert not out.exists()
    # no file appeared anywhere: not beside the export, not where the '../' would lead
    assert files_under(tmp_path) - before <= {"out"}
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    assert not any(p.name.startswith("escaped") for p in tmp_path.parent.parent.glob("**/escaped*"))
    assert not Path("/tmp/escaped-abs.c3d").exists()


def test_export_of_a_clean_dataset_still_works(demo, tmp_path):
    n = export_release(demo, tmp_path / "rel")
    assert n["media_files"] == 4  # the two C3D files, and each dance's music under the dance_id it was given
    assert sorted(p.name for p in (tmp_path / "rel" / "raw_c3d").iterdir()) == ["demo-C.c3d", "demo-W.c3d"]
    music = sorted(
        str(p.relative_to(tmp_path / "rel" / "music")) for p in (tmp_path / "rel" / "music").rglob("*") if p.is_file()
    )
    assert len(music) == 2 and {m.split("/")[0] for m in music} == {"C", "W"}


def test_export_does_not_read_a_fifo_stored_in_place_of_a_c3d_file(demo, tmp_path):
    import os

    rel = demo.read("c3d_files")["path"][0]
    p = demo.root / rel
    p.unlink()
    os.mkfifo(p)
    with pytest.raises(DatasetError, match="FIFO"):
        export_release(demo, tmp_path / "rel")
    assert not (tmp_path / "rel").exists()
