"""Files handed over by a browser: size-limited, names sanitised, content checked, then stored by the dataset layer.

An upload arrives as a name and bytes. The name is untrusted: only its
sanitised stem becomes a key and only a known suffix is kept, and nothing is
written under that name (stored files are content-addressed by
:meth:`dataset.store.Dataset.store_file`). The bytes are spooled to a private
temporary file outside the dataset, checked by content (audio must decode, a
C3D file must parse), and removed afterwards whatever happens.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

from dataset.records import Track
from dataset.store import Dataset, DatasetError
from dataset.tracks import AUDIO_SUFFIXES, add_track, track_id_from_name

MAX_AUDIO_BYTES = 200 * 1024 * 1024  # a 10-minute WAV at 44.1 kHz stereo is about 100 MB
MAX_C3D_BYTES = 200 * 1024 * 1024  # the release's largest C3D file is about 30 MB
C3D_SUFFIXES = (".c3d",)


def safe_stem(name: str) -> str:
    """A key from an untrusted file name: its last path component's stem, letters, digits, '_', '.', '-' only."""
    base = re.split(r"[\\/]", name or "")[-1]
    return track_id_from_name(base)


def _suffix(name: str, allowed: tuple[str, ...]) -> str:
    suffix = Path(re.split(r"[\\/]", name or "")[-1]).suffix.lower()
    if suffix not in allowed:
        raise DatasetError(f"{name!r}: unsupported file type {suffix or '(none)'}; use {', '.join(allowed)}")
    return suffix


def _check_size(name: str, data: bytes, limit: int) -> None:
    if not data:
        raise DatasetError(f"{name!r}: the file is empty")
    if len(data) > limit:
        raise DatasetError(f"{name!r}: {len(data) / 2**20:.1f} MiB is over the upload limit of {limit / 2**20:.0f} MiB")


def add_track_upload(ds: Dataset, name: str, data: bytes, dance_type: str, title: str | None = None) -> Track:
    """Add uploaded music as a track (refused unless it decodes as audio)."""
    _check_size(name, data, MAX_AUDIO_BYTES)
    suffix = _suffix(name, AUDIO_SUFFIXES)
    stem = safe_stem(name)
    with tempfile.TemporaryDirectory(prefix="choreo-upload-") as tmp:
        p = Path(tmp) / f"upload{suffix}"
        p.write_bytes(data)
        return add_track(ds, p, dance_type, title=title or Path(stem).stem, track_id=stem)


def add_c3d_upload(ds: Dataset, name: str, data: bytes, c3d_id: str | None = None):
    """Add an uploaded C3D file (refused unless it parses as C3D); returns the mocap module's ingest result."""
    from dataset.mocap.library import add_c3d_files

    _check_size(name, data, MAX_C3D_BYTES)
    suffix = _suffix(name, C3D_SUFFIXES)
    key = c3d_id or safe_stem(name)
    with tempfile.TemporaryDirectory(prefix="choreo-upload-") as tmp:
        p = Path(tmp) / f"upload{suffix}"
        p.write_bytes(data)
        return add_c3d_files(ds, [p], ids=[key])[0]
