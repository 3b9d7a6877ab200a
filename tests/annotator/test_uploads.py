"""Uploads: size limit, sanitised names, content (not the extension) checked, nothing written outside the dataset."""

from __future__ import annotations

import io
import re

import numpy as np
import pytest
import soundfile as sf

from choreo.annotator import uploads
from choreo.dataset.demo import synth_markers, write_c3d
from choreo.dataset.store import DatasetError


def wav_bytes(seconds: float = 12.0, sr: int = 22050) -> bytes:
    buf = io.BytesIO()
    sf.write(
        buf,
        0.1 * np.sin(np.linspace(0, 2 * np.pi * 440 * seconds, int(seconds * sr))).astype(np.float32),
        sr,
        format="WAV",
    )
    return buf.getvalue()


def files_outside(root, before):
    return {p for p in root.parent.rglob("*") if not p.is_relative_to(root)} - before


def test_audio_upload_with_a_hostile_name_lands_content_addressed_inside(demo):
    before = {p for p in demo.root.parent.rglob("*") if not p.is_relative_to(demo.root)}
    tr = uploads.add_track_upload(demo, "../../etc/evil name;rm -rf.wav", wav_bytes(), "W")
    assert (
        tr.track_id == "W-1"
        and tr.title == "evil name;rm -rf"  # the name as given, without its folders: a title is only shown
        and tr.path.startswith("audio/")
        and tr.path.endswith(".wav")
    )
    assert demo.resolve(tr.path).exists()
    assert files_outside(demo.root, before) == set()


@pytest.mark.parametrize(
    "name, data, match",
    [
        ("song.wav", b"", "empty"),
        (
            "song.wav",
            b"not audio at all" * 100,
            r"^'song.wav': not an audio file \(it begins with text b'not audio at', not an MP3, WAV, FLAC or OGG "
            r"header\)$",
        ),
        (
            "song.mp3",
            b"ID3\x03\x00" + b"\x00" * 500,
            r"^'song.mp3': not an audio file \(it begins like MP3 but does not decode as MP3 audio\)$",
        ),
        ("song.exe", b"MZ" * 100, "unsupported file type"),
        ("song", b"x" * 100, "unsupported file type"),
    ],
)
def test_bad_audio_uploads_are_refused(demo, name, data, match):
    rev = demo.manifest().revision
    with pytest.raises(DatasetError, match=match):
        uploads.add_track_upload(demo, name, data, "W")
    assert demo.manifest().revision == rev


def test_size_limit(demo, monkeypatch):
    monkeypatch.setattr(uploads, "MAX_UPLOAD_AUDIO_BYTES", 1000)
    with pytest.raises(DatasetError, match="over the upload limit"):
        uploads.add_track_upload(demo, "big.wav", wav_bytes(), "W")


def test_c3d_upload(demo, tmp_path):
    p = tmp_path / "take.c3d"
    write_c3d(p, synth_markers(200, 100.0))
    res = uploads.add_c3d_upload(demo, "C:\\captures\\take 7.c3d", p.read_bytes())
    assert (res.c3d_id, res.status, res.n_frames) == ("take-7", "added", 200)
    with pytest.raises(DatasetError, match="not a C3D file"):
        uploads.add_c3d_upload(demo, "fake.c3d", b"RIFF" * 100)
    with pytest.raises(
        uploads.DuplicateUpload,
        match=r"'again.c3d': the same C3D file \(SHA-256 [0-9a-f]{12}\.\.\.\) is already take-7",
    ) as exc:
        uploads.add_c3d_upload(demo, "again.c3d", p.read_bytes())
    assert exc.value.existing == "take-7"


@pytest.mark.parametrize(
    "data, says",
    [
        (b"RIFF" * 100, r"not a C3D file \(it begins like WAV audio; music is added on the Tracks page\)"),
        (b"hello, this is text", r"not a C3D file \(it begins with text b'hello, this ', not a C3D header\)"),
        (
            b"\x00\x50" + b"\x00" * 600,
            r"not a readable C3D file \(its header points the parameter section at block 0\)",
        ),
    ],
)
def test_a_refused_c3d_upload_names_the_file_as_given_in_plain_words(demo, data, says):
    """Not the server's temporary file ("/tmp/choreo-upload-.../upload.c3d"), nor "byte 2 is not 0x50"."""
    with pytest.raises(DatasetError) as exc:
        uploads.add_c3d_upload(demo, "C:\\captures\\take 7.c3d", data)
    assert re.fullmatch(r"'C:\\\\captures\\\\take 7\.c3d': " + says, str(exc.value)), str(exc.value)
    assert "upload" not in str(exc.value) and "0x50" not in str(exc.value)


def test_a_refusal_from_the_dataset_layer_names_the_upload_not_the_temporary_file(demo, monkeypatch):
    from choreo.dataset.mocap import ingest

    def refuse(ds, paths, ids, actor=None):
        raise DatasetError(f"{paths[0]}: holds no frames (its header's frame range is empty)")

    monkeypatch.setattr(ingest, "add_c3d_files", refuse)
    with pytest.raises(DatasetError, match=r"^'take\.c3d': holds no frames \(its header's frame range is empty\)$"):
        uploads.add_c3d_upload(demo, "take.c3d", b"\x02\x50" + b"\x00" * 600)


def test_uploaded_tracks_get_release_style_ids_and_duplicates_are_named(demo):
    a = uploads.add_track_upload(demo, "first.wav", wav_bytes(12.0), "W")
    b = uploads.add_track_upload(demo, "second.wav", wav_bytes(13.0), "W")
    c = uploads.add_track_upload(demo, "third.wav", wav_bytes(14.0), "T")
    assert (a.track_id, b.track_id, c.track_id) == ("W-1", "W-2", "T-1")
    rev = demo.manifest().revision
    with pytest.raises(
        uploads.DuplicateUpload,
        match=r"'copy of first.wav': the same audio \(SHA-256 [0-9a-f]{12}\.\.\.\) is already track W-1; nothing was "
        r"added",
    ) as exc:
        uploads.add_track_upload(demo, "copy of first.wav", wav_bytes(12.0), "T")
    assert exc.value.existing == "W-1" and demo.manifest().revision == rev


def test_next_track_id_follows_the_highest_number():
    import pandas as pd

    from choreo.dataset.tracks import next_track_id

    tracks = pd.DataFrame({"track_id": ["W-22", "W-3", "W-x", "T-9", "W-22b"]})
    assert next_track_id(tracks, "W") == "W-23" and next_track_id(tracks, "R") == "R-1"


def test_an_uploaded_track_is_titled_by_its_file_name_as_given(demo):
    got = uploads.add_track_upload(demo, "C:\\music\\Op. 64 No. 2 (Moon River).wav", wav_bytes(12.0), "W")
    assert got.title == "Op. 64 No. 2 (Moon River)"
    assert demo.read("tracks").set_index("track_id").loc[got.track_id, "title"] == "Op. 64 No. 2 (Moon River)"


def test_two_people_uploading_a_track_of_one_type_at_once_get_two_numbers(demo, monkeypatch):
    """The number is chosen inside the write: an upload that read the tracks before another's committed still gets
    the next free number, not a refusal."""
    real, bo = uploads._not_audio, []

    def meanwhile(name, data):  # Bo's upload commits while Ana's is being checked
        if not bo:
            bo.append(None)
            bo[0] = uploads.add_track_upload(demo, "bo.wav", wav_bytes(13.0), "W")
        return real(name, data)

    monkeypatch.setattr(uploads, "_not_audio", meanwhile)
    ana = uploads.add_track_upload(demo, "ana.wav", wav_bytes(12.0), "W")
    assert (bo[0].track_id, ana.track_id) == ("W-1", "W-2")
    assert demo.manifest().message == "add track W-2"  # the history names the number chosen


def test_mp3_frames_are_recognised_by_their_sync_with_or_without_a_tag(demo):
    from choreo.dataset.media import audio_format

    for head in (b"ID3\x04", b"\xff\xfb\x90", b"\xff\xfa\x90", b"\xff\xf3\x80", b"\xff\xf2\x80", b"\xff\xe3\x18"):
        assert audio_format(head) == "MP3", head  # MPEG-1/2 with and without CRC, MPEG-2.5
    assert [audio_format(h) for h in (b"RIFF", b"fLaC", b"OggS", b"\xff\x00", b"hello", b"")] == [
        "WAV",
        "FLAC",
        "OGG",
        None,
        None,
        None,
    ]
    buf = io.BytesIO()
    sf.write(buf, np.zeros(22050 * 12, dtype=np.float32), 22050, format="MP3")  # no ID3 tag: a bare frame sync
    assert buf.getvalue()[:1] == b"\xff"
    assert uploads.add_track_upload(demo, "bare.mp3", buf.getvalue(), "W").track_id == "W-1"
