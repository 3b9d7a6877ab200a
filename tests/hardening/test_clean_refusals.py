"""Hostile values that used to end in 'internal error' (exit 4) get a message and exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from choreo.cli import main
from choreo.dataset.store import Dataset


def _dances(mini: Path, edit) -> None:
    p = mini / "choreography" / "C.json"
    dances = json.loads(p.read_text())
    p.write_text(edit(dances))


def _set_first(field, value):
    def edit(dances):
        text = json.dumps(dances)
        return text.replace(f'"{field}": {json.dumps(dances[0][field])}', f'"{field}": {value}', 1)

    return edit


def _csv_cell(mini: Path, column: int, value: str) -> None:
    p = mini / "movement_interval.csv"
    lines = p.read_bytes().split(b"\r\n")
    cells = lines[1].split(b",")
    cells[column] = value.encode()
    lines[1] = b",".join(cells)
    p.write_bytes(b"\r\n".join(lines))


def _c3d(mini: Path) -> Path:
    return mini / "raw_c3d" / "mm_tg_02_1.c3d"


CASES = {
    "dance_id 1e30": (lambda m: _dances(m, _set_first("dance_id", "1e30")), "dance_id"),
    "start_pos 5000 digits": (lambda m: _dances(m, _set_first("start_pos", "9" * 5000)), "C.json"),
    "durations float 1e20": (
        lambda m: _dances(m, lambda d: json.dumps(d).replace('"durations": [', '"durations": [1e20, ', 1)),
        "durations",
    ),
    "nested JSON": (
        lambda m: (m / "choreography" / "C.json").write_text("[" * 100_000 + "]" * 100_000),
        "nested too deeply",
    ),
    "beats 1e20": (lambda m: _csv_cell(m, 6, "1e20"), "beats is '1e20'"),
    "frame 5000 digits": (lambda m: _csv_cell(m, 4, "9" * 5000), "not a finite number"),
    "directory for C.json": (
        lambda m: ((m / "choreography" / "C.json").unlink(), (m / "choreography" / "C.json").mkdir()),
        "is a directory",
    ),
    "directory for a C3D": (lambda m: (_c3d(m).unlink(), _c3d(m).mkdir()), "is a directory"),
    "C3D first byte 0": (
        lambda m: _c3d(m).write_bytes(b"\x00" + _c3d(m).read_bytes()[1:]),
        "mm_tg_02_1.c3d: not a readable C3D file",
    ),
    "C3D parameter block past the end": (
        lambda m: _c3d(m).write_bytes(b"\xff" + _c3d(m).read_bytes()[1:20000]),
        "mm_tg_02_1.c3d",
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_import_refuses_cleanly(mini, tmp_path, capsys, name):
    mutate, expected = CASES[name]
    mutate(mini)
    rc = main(["import-choreonet", str(mini), str(tmp_path / "ds"), "--no-decode"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert expected in err
    assert "internal error" not in err and "Traceback" not in err
    assert not (tmp_path / "ds").exists()


def test_c3d_labels_with_bit_flips_are_read_and_reported(mini, tmp_path, capsys):
    p = _c3d(mini)
    data = bytearray(p.read_bytes())
    i = data.find(b"LFHD")
    data[i], data[i + 1] = 0xFF, 0xC3  # not UTF-8 (ezc3d hands these over as surrogates)
    p.write_bytes(bytes(data))
    ds_path = tmp_path / "ds"
    assert main(["import-choreonet", str(mini), str(ds_path), "--no-decode"]) == 0, capsys.readouterr().err
    notes = Dataset.open(ds_path).manifest().import_report["notes"]
    assert any("mm_tg_02_1.c3d: marker labels [0] are not UTF-8" in n for n in notes)
    assert main(["mocap", "add", str(ds_path), str(p), "--id", "again"]) == 0


def test_a_lock_that_is_a_directory_is_a_clean_refusal(demo, capsys):
    (demo.root / ".dataset.lock").unlink(missing_ok=True)
    (demo.root / ".dataset.lock").mkdir()
    rc = main(["grid", str(demo.root), "demo-waltz", "insert", "1.234"])
    err = capsys.readouterr().err
    assert rc == 2 and ".dataset.lock: the lock file is a directory" in err


@pytest.mark.parametrize(
    "args,expected",
    [
        (["insert", "nan"], "finite"),
        (["insert", "1e400"], "finite"),
        (["delete", "1e30"], "whole number"),
        (["delete", "99999"], "outside the grid"),
        (["shift-phase", "3"], "fraction"),
    ],
)
def test_grid_arguments_are_checked(demo, capsys, args, expected):
    rc = main(["grid", str(demo.root), "demo-waltz", *args])
    err = capsys.readouterr().err
    assert rc == 2 and expected in err, err


def test_control_characters_from_data_are_escaped_on_the_terminal(mini, tmp_path, capsys):
    _dances(mini, lambda d: json.dumps([{**d[0], "name": "EVIL\x1b]0;owned\x07\x00"}, d[1]]))
    rc = main(["import-choreonet", str(mini), str(tmp_path / "ds"), "--no-decode"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "\x1b" not in err and "\x00" not in err and "\x07" not in err
    assert "EVIL\\x1b]0;owned\\x07\\x00" in err
