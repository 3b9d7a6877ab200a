"""Titles and names shown to people hold no control character: track titles, the dataset title, dance-type names."""

from __future__ import annotations

import shutil

import pytest
from inprocess import run_cli

from choreo.dataset.store import DatasetError, check_title
from choreo.dataset.tracks import add_track

# C0 (tab and line breaks included), DEL and C1, at the start, inside and at the end
CONTROL = ["\x00nul", "red \x1b[31mtext", "two\nlines", "tab\there", "cr\r", "\x7fdel", "next\x85line", "end\x9f"]
FINE = ["Op. 64 No. 2", "Danza — ¿por qué? 舞", "x" * 300]


@pytest.mark.parametrize("text", CONTROL)
def test_a_control_character_is_refused_with_where_it_is(text):
    i = next(i for i, c in enumerate(text) if ord(c) < 0x20 or 0x7F <= ord(c) <= 0x9F)
    with pytest.raises(DatasetError, match=rf"at character {i + 1}\); nothing was written") as exc:
        check_title(text, "track title")
    assert f"U+{ord(text[i]):04X}" in str(exc.value)
    assert "\x1b" not in str(exc.value)  # the value is shown escaped


@pytest.mark.parametrize("text", FINE)
def test_printable_text_passes(text):
    assert check_title(text, "track title") == text


def _state(ds):
    return ds.manifest().revision, sorted(p.relative_to(ds.root).as_posix() for p in ds.root.rglob("*"))


def _audio(demo, tmp_path, name="song.wav"):
    src = demo.resolve(demo.read("tracks")["path"].iloc[0])
    return shutil.copyfile(src, tmp_path / name)


@pytest.mark.parametrize(
    "args, says",
    [
        (["track-add", "{ds}", "{song}", "--type", "W", "--title", "red \x1b[31mtext"], r"'red \x1b[31mtext'"),
        (["card", "{ds}", "--title", "two\nlines"], r"dataset title 'two\nlines'"),
        (
            ["dance-type", "add", "{ds}", "gBR", "--name", "Break\x85", "--beats-per-bar", "4", "--tempo", "80:130"],
            r"dance type 'gBR': name 'Break\x85'",
        ),
        (  # bytes of the command line that were no UTF-8 reach Python as surrogates
            ["dance-type", "add", "{ds}", "gBR", "--name", "Break\udc85", "--beats-per-bar", "4", "--tempo", "80:130"],
            "is not UTF-8 text (at character 6)",
        ),
    ],
)
def test_the_commands_refuse_it_with_exit_2_and_write_nothing(demo, tmp_path, args, says):
    song = _audio(demo, tmp_path)
    before = _state(demo)
    p = run_cli(*[a.format(ds=demo.root, song=song) for a in args])
    assert p.returncode == 2, p.stderr
    assert says in p.stderr and "internal error" not in p.stderr
    assert _state(demo) == before


def test_a_file_name_with_a_control_character_is_no_title(demo, tmp_path):
    song = _audio(demo, tmp_path, "x\ty.wav")
    before = _state(demo)
    with pytest.raises(DatasetError, match=r"track title \(the file's name\) 'x\\ty' holds a control character"):
        add_track(demo, song, "W")
    assert _state(demo) == before
    assert add_track(demo, song, "W", title="x y").title == "x y"  # a title given instead
