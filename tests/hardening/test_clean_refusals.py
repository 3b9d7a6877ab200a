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


def _wav(path: Path, seconds: float = 2.0) -> Path:
    import numpy as np
    import soundfile as sf

    sf.write(path, np.zeros(int(22050 * seconds), dtype="float32"), 22050, subtype="PCM_16")
    return path


def test_audio_that_is_missing_empty_or_text_is_named_as_such(demo, tmp_path, capsys):
    (tmp_path / "empty.wav").write_bytes(b"")
    (tmp_path / "notes.mp3").write_text("hello, these are my notes")
    (tmp_path / "folder.wav").mkdir()
    for name, says in [
        ("gone.wav", "gone.wav: no such file"),
        ("empty.wav", "empty.wav: empty file, not audio"),
        ("notes.mp3", "notes.mp3: not an audio file (it begins with text b'hello, these'"),
        ("folder.wav", "folder.wav: is a folder, not an audio file"),
    ]:
        assert main(["track-add", str(demo.root), str(tmp_path / name), "--type", "W"]) == 2
        err = capsys.readouterr().err
        assert says in err and "System error" not in err and "possibly a pipe" not in err, err


def test_a_wav_cut_short_is_reported_at_once_and_by_the_validator(demo, tmp_path, capsys):
    whole = _wav(tmp_path / "whole.wav", 4.0).read_bytes()
    cut = tmp_path / "cut.wav"
    cut.write_bytes(whole[: len(whole) // 2])  # its header still says 4 s
    assert main(["track-add", str(demo.root), str(cut), "--type", "W"]) == 0
    assert "the header claims 4.00 s but only 2.00 s decode" in capsys.readouterr().err
    assert main(["validate", str(demo.root)]) == 1
    assert "file.audio_truncated" in capsys.readouterr().out
    assert main(["track-add", str(demo.root), str(_wav(tmp_path / "fine.wav")), "--type", "T"]) == 0
    assert "warning" not in capsys.readouterr().err  # a whole WAV is whole
    from choreo.dataset.media import probe_audio

    assert probe_audio(cut, decode=False).duration_s == pytest.approx(2.0, abs=0.01)  # what is there, not declared
    # a writer that could not seek back leaves a placeholder size (sox 0x7ffff000, arecord 0x80000000): not a claim
    whole_wav = tmp_path / "whole.wav"
    for placeholder in (0x7FFFF000, 0x80000000, 0xFFFFFFFF):
        data = bytearray(whole_wav.read_bytes())
        at = data.index(b"data") + 4
        data[at : at + 4] = placeholder.to_bytes(4, "little")
        streamed = tmp_path / f"streamed-{placeholder:x}.wav"
        streamed.write_bytes(bytes(data))
        info = probe_audio(streamed)
        assert info.header_duration_s == pytest.approx(4.0, abs=0.01) and info.duration_s == pytest.approx(
            4.0, abs=0.01
        )


def test_runs_that_cannot_be_used_are_named_with_exit_2(tmp_path, capsys):
    import shutil

    from choreo.baselines.cau.train import load_run

    (tmp_path / "afile").write_text("x")
    with pytest.raises(Exception, match="afile: is a file, not a run; give the run's folder"):
        load_run(tmp_path / "afile")
    motion = tmp_path / "motion"
    motion.mkdir()
    (motion / "weights.safetensors").write_text("not weights")
    from choreo.baselines.motion.io import RUN_FILE, read_run

    (motion / RUN_FILE).write_text(json.dumps({"format": "fmt"}))
    _, weights = read_run(motion, "fmt", "a motion run", "train one")
    with pytest.raises(Exception, match="weights.safetensors: not readable safetensors weights"):
        weights()
    shutil.rmtree(motion)
    assert main(["train", "cau", str(tmp_path), "--model", "ngram", "-o", str(tmp_path / "r"), "--epochs", "0"]) == 2
    assert "--epochs: expected 1 or more, got 0" in capsys.readouterr().err
