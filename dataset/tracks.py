"""Adding music to a dataset: the file is checked by its content, copied content-addressed, and recorded."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

from choreo.dataset.accounts import require
from choreo.dataset.media import MediaError, probe_audio
from choreo.dataset.records import Track, known_dance_types
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import Dataset, DatasetError, check_title

AUDIO_SUFFIXES = (".mp3", ".wav", ".flac", ".ogg")


def track_id_from_name(name: str) -> str:
    """A track key from a file name: letters, digits, '_', '.', '-' only."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "-", Path(name).stem).strip("-.") or "track"
    return stem if stem[0].isalnum() else f"t{stem}"


def next_track_id(tracks: pd.DataFrame, dance_type: str) -> str:
    """The release's style of track id: the dance type and the next free number ("W-23" after W-22)."""
    pat = re.compile(rf"^{re.escape(dance_type)}-(\d+)$")
    taken = [int(m.group(1)) for t in tracks["track_id"].astype(str) if (m := pat.match(t))]
    return f"{dance_type}-{max(taken, default=0) + 1}"


def add_track(
    ds: Dataset,
    src: Path,
    dance_type: str,
    title: str | None = None,
    track_id: str | None = None,
    numbered: bool = False,
    *,
    actor: object = None,
) -> Track:
    """Add the audio file ``src`` as a track; refuses non-audio content whatever its extension.

    Its id is ``track_id``, else with ``numbered`` the type's next free number (chosen in the transaction, so two
    people adding a track of one type at once get two numbers), else one made from the file's name.
    ``actor``: with accounts, an admin's session (:func:`choreo.dataset.accounts.require`; None is not checked).
    """
    require(ds, actor, "manage_tracks")
    src = Path(src)
    known = known_dance_types(ds.manifest().dance_types)
    if dance_type not in known:
        raise DatasetError(
            f"{ds.root}: unknown dance type {dance_type!r}; use one of "
            f"{', '.join(f'{k} ({v})' for k, v in known.items())}, "
            f"or declare it first: choreo dance-type add {ds.root} {dance_type} --name NAME --beats-per-bar N --tempo "
            "MIN:MAX"
        )
    if src.suffix.lower() not in AUDIO_SUFFIXES:
        raise DatasetError(f"{src}: unsupported file type {src.suffix!r}; use {', '.join(AUDIO_SUFFIXES)}")
    if src.is_dir():
        raise DatasetError(f"{src}: is a folder, not an audio file")
    if not src.is_file():
        raise DatasetError(f"{src}: no such file")
    title = check_title(title or Path(src.name).stem, "track title" if title else "track title (the file's name)")
    try:
        info = probe_audio(src, decode=True)
    except MediaError as exc:
        raise DatasetError(str(exc)) from None
    tid = track_id or (f"next {dance_type}" if numbered else track_id_from_name(src.name))
    with ds.transaction(f"add track {tid}") as txn:
        tracks = txn.read("tracks")
        if numbered and not track_id:
            tid = next_track_id(tracks, dance_type)
            txn.message = f"add track {tid}"
        if (tracks["track_id"] == tid).any():
            raise DatasetError(f"{ds.root}: track '{tid}' exists already; pass another track id")
        rel, digest = ds.store_file(src, "audio", src.suffix)
        row = Track(
            track_id=tid,
            dance_type=dance_type,
            title=title,
            path=rel,
            sha256=digest,
            duration_s=info.duration_s,
            header_duration_s=info.header_duration_s,
            sample_rate_hz=info.sample_rate_hz,
            n_channels=info.n_channels,
            release_dance_id=None,
        )
        txn.write("tracks", pd.concat([tracks, frame_from_records("tracks", [row])], ignore_index=True))
    return row
