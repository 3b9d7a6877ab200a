"""Opening audio: what the C decoder prints on its own becomes the toolkit's note, once per file, naming it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import soundfile as sf

from choreo.dataset import media
from choreo.dataset.media import decode_audio, decode_audio_bytes, open_audio, probe_audio

# music/T/7.mp3 of the release is cut short: its Info header (after a 632-byte ID3v2 tag) counts 0x005F20A6 =
# 6234278 bytes of stream, the file holds 2319360 - 632 = 2318728 of them, 37%. The decoder prints
# "Warning: Xing stream size off by more than 1%, fuzzy seeking may be even more fuzzy than by design!" on each open.
CUT = "music/T/7.mp3"
SIZES = "its Xing header counts 6234278 bytes of MP3 stream but the file holds 2318728 (37%): probably cut short"


def test_a_cut_mp3_gets_one_note_in_the_toolkits_words(release, capfd):
    path = release / CUT
    info = probe_audio(path)
    assert info.notes == (f"{path}: {SIZES}; its length is measured by decoding it, not taken from the header",)
    notes: list[str] = []
    decode_audio(path, notes)
    assert len(notes) == 1 and notes[0].startswith(f"{path}: {SIZES}")
    assert "Xing" not in capfd.readouterr().err  # the decoder's own line no longer reaches the terminal


def test_bytes_read_from_elsewhere_get_the_same_note(release, capfd):
    notes: list[str] = []
    samples, rate = decode_audio_bytes((release / CUT).read_bytes(), "s3://bucket/T-7.mp3", notes)
    assert notes == [f"s3://bucket/T-7.mp3: {SIZES}; its length is measured by decoding it, not taken from the header"]
    assert (len(samples), rate) == (4257839, 44100)  # the 96.55 s that decode; the note did not move the reader
    assert "Xing" not in capfd.readouterr().err


def test_a_complete_mp3_has_no_note(release, capfd):
    assert probe_audio(release / "music" / "W" / "1.mp3").notes == ()
    assert capfd.readouterr().err == ""


def test_other_text_on_the_descriptor_is_passed_on(monkeypatch, tmp_path, capfd):
    class Opened:  # stands in for the decoder: prints its message and another thread's line on descriptor 2
        def __init__(self, source):
            os.write(2, b"Warning: Xing stream size off by more than 1%, fuzzy seeking ...\nanother thread's line\n")

    monkeypatch.setattr(sf, "SoundFile", Opened)
    fh, notes = open_audio(str(tmp_path / "gone.mp3"), "gone.mp3")
    assert isinstance(fh, Opened)
    assert notes == [
        "gone.mp3: its Xing header counts a stream size more than 1% off the file's size (cut short, or added to?); "
        "its length is measured by decoding it, not taken from the header"
    ]
    assert capfd.readouterr().err == "another thread's line\n"


def test_a_failed_open_passes_on_what_the_decoder_printed(monkeypatch, capfd):
    def refuse(source):
        os.write(2, b"[mpg123] giving up\n")
        raise RuntimeError("no frames")

    monkeypatch.setattr(sf, "SoundFile", refuse)
    with pytest.raises(RuntimeError, match="no frames"):
        open_audio("x.mp3", "x.mp3")
    assert capfd.readouterr().err == "[mpg123] giving up\n"
    assert not media._FD2_LOCK.locked()


def test_import_and_validate_say_it_once_per_file(release, tmp_path):
    src = tmp_path / "release"
    (src / "choreography").mkdir(parents=True)
    dances = [d for d in json.loads((release / "choreography" / "T.json").read_text()) if d["dance_id"] == 7]
    (src / "choreography" / "T.json").write_text(json.dumps(dances))
    (src / "movement_interval.csv").write_text(
        "c3d_file,movement_tag,fake_start_frame,fake_end_frame,start_frame,end_frame,beats"
    )
    (src / "music" / "T").mkdir(parents=True)
    (src / "music" / "T" / "7.mp3").write_bytes((release / CUT).read_bytes())

    def choreo(*args):
        return subprocess.run([sys.executable, "-m", "choreo", *map(str, args)], capture_output=True, text=True)

    p = choreo("import-choreonet", src, tmp_path / "ds")
    assert p.returncode == 0, p.stderr
    assert f"note: {src / CUT}: {SIZES}" in p.stdout
    assert (p.stdout + p.stderr).count("Xing") == 1  # the note, not the decoder's line (printed twice before)
    p = choreo("validate", tmp_path / "ds")
    assert p.returncode == 1  # the dance ends after the 96.55 s that decode
    assert "Xing" not in p.stderr
    (line,) = [ln for ln in p.stdout.splitlines() if "Xing" in ln]
    assert line.startswith("INFO    file.audio_stream_size     tracks[T-7]: audio/") and SIZES in line
