"""Files handed over by a browser: size-limited, names sanitised, content checked, then stored by the dataset layer.

An upload arrives as a name and bytes. The name is untrusted: only its
sanitised stem becomes a key and only a known suffix is kept, and nothing is
written under that name (stored files are content-addressed by
:meth:`choreo.dataset.store.Dataset.store_file`). The bytes are spooled to a private
temporary file outside the dataset, checked by content (audio must decode, a
C3D file must parse), and removed afterwards whatever happens. Every refusal
names the file as the person gave it, never the temporary file's path.

An uploaded track's features are computed in the background of the server
(:func:`feature_queue`), so the page stays usable while they are.
"""

from __future__ import annotations

import hashlib
import re
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd

from choreo.dataset.media import MediaError, audio_format, not_audio_reason, probe_audio
from choreo.dataset.music.background import FeatureQueue
from choreo.dataset.records import Track
from choreo.dataset.store import Dataset, DatasetError
from choreo.dataset.tracks import AUDIO_SUFFIXES, add_track, track_id_from_name

MAX_UPLOAD_AUDIO_BYTES = 200 * 1024 * 1024  # a 10-minute WAV at 44.1 kHz stereo is about 100 MB
MAX_UPLOAD_C3D_BYTES = 200 * 1024 * 1024  # the release's largest C3D file is about 30 MB
C3D_SUFFIXES = (".c3d",)


def safe_stem(name: str) -> str:
    """A key from an untrusted file name: its last path component's stem, letters, digits, '_', '.', '-' only."""
    base = re.split(r"[\\/]", name or "")[-1]
    return track_id_from_name(base)


def _given_stem(name: str) -> str:
    """The file's name as the person gave it, without folders or suffix ("Op. 64 No. 2" of "Op. 64 No. 2.mp3")."""
    return Path(re.split(r"[\\/]", name or "")[-1]).stem.strip() or "untitled"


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


class DuplicateUpload(DatasetError):
    """The uploaded file's content is already in the dataset (same SHA-256), under ``existing``."""

    def __init__(self, message: str, existing: str):
        super().__init__(message)
        self.existing = existing


def _same_content(table: pd.DataFrame, key: str, digest: str) -> str | None:
    hit = table[table["sha256"] == digest]
    return None if hit.empty else str(hit.iloc[0][key])


def _not_audio(name: str, data: bytes) -> str | None:
    """Why ``data`` cannot be audio, judged by how it begins; None when it might be."""
    why = not_audio_reason(data[:12])
    return None if why is None else f"{name!r}: {why}"


def add_track_upload(
    ds: Dataset, name: str, data: bytes, dance_type: str, title: str | None = None, *, actor: object = None
) -> Track:
    """Add uploaded music as a track with the next id of its dance type (refused unless it decodes as audio).

    The same audio already in the dataset (same SHA-256) is refused with
    :class:`DuplicateUpload` naming the track that has it.
    """
    _check_size(name, data, MAX_UPLOAD_AUDIO_BYTES)
    suffix = _suffix(name, AUDIO_SUFFIXES)
    digest = hashlib.sha256(data).hexdigest()
    tracks = ds.read("tracks")
    existing = _same_content(tracks, "track_id", digest)
    if existing is not None:
        raise DuplicateUpload(
            f"{name!r}: the same audio (SHA-256 {digest[:12]}...) is already track {existing}; nothing was added",
            existing,
        )
    why = _not_audio(name, data)
    if why:
        raise DatasetError(why)
    with tempfile.TemporaryDirectory(prefix="choreo-upload-") as tmp:
        p = Path(tmp) / f"upload{suffix}"
        p.write_bytes(data)
        try:
            probe_audio(p, decode=True)
        except MediaError:
            # libsndfile's reason names the temporary file and, for a damaged MP3, claims it does not exist.
            fmt = audio_format(data[:12])
            raise DatasetError(
                f"{name!r}: not an audio file (it begins like {fmt} but does not decode as {fmt} audio)"
            ) from None
        # the title is the file's name as the person gave it ("Op. 64 No. 2"); the stored file's name is made safe
        with _named(name, p):
            return add_track(ds, p, dance_type, title=title or _given_stem(name), numbered=True, actor=actor)


def add_c3d_upload(ds: Dataset, name: str, data: bytes, c3d_id: str | None = None, *, actor: object = None):
    """Add an uploaded C3D file (refused unless it parses as C3D); returns the mocap module's ingest result."""
    from choreo.dataset.mocap.ingest import add_c3d_files

    _check_size(name, data, MAX_UPLOAD_C3D_BYTES)
    suffix = _suffix(name, C3D_SUFFIXES)
    digest = hashlib.sha256(data).hexdigest()
    existing = _same_content(ds.read("c3d_files"), "c3d_id", digest)
    if existing is not None:
        raise DuplicateUpload(
            f"{name!r}: the same C3D file (SHA-256 {digest[:12]}...) is already {existing}; nothing was added", existing
        )
    why = _not_c3d(name, data)
    if why:
        raise DatasetError(why)
    key = c3d_id or safe_stem(name)
    with tempfile.TemporaryDirectory(prefix="choreo-upload-") as tmp:
        p = Path(tmp) / f"upload{suffix}"
        p.write_bytes(data)
        with _named(name, p):
            return add_c3d_files(ds, [p], ids=[key], actor=actor)[0]


def _not_c3d(name: str, data: bytes) -> str | None:
    """Why ``data`` cannot be a C3D file, judged by how it begins (the second byte of every C3D file is 0x50); None
    when it might be."""
    if len(data) >= 2 and data[1] == 0x50:
        return None
    fmt = audio_format(data[:12])
    if fmt is not None:
        return f"{name!r}: not a C3D file (it begins like {fmt} audio; music is added on the Tracks page)"
    head = data[:12]
    looks = "text" if all(32 <= b < 127 or b in (9, 10, 13) for b in head) else "binary data"
    return f"{name!r}: not a C3D file (it begins with {looks} {head!r}, not a C3D header)"


@contextmanager
def _named(name: str, tmp_path: Path) -> Iterator[None]:
    """Refusals from the dataset layer name the file as the person gave it, not the temporary file it was read from."""
    try:
        yield
    except DatasetError as exc:
        if isinstance(exc, DuplicateUpload) or str(tmp_path) not in str(exc):
            raise
        raise DatasetError(str(exc).replace(str(tmp_path), repr(name))) from None


_QUEUES: dict[str, FeatureQueue] = {}
_QUEUES_LOCK = threading.Lock()


def feature_queue(ds: Dataset) -> FeatureQueue:
    """The server's one background feature queue of the dataset, shared by every tab (an upload's features run
    there, one request after another, while pages go on). The first call also loads the networks in the
    background, so the first upload does not wait for them."""
    key = str(Path(ds.root).resolve())
    with _QUEUES_LOCK:
        q = _QUEUES.get(key)
        if q is None:
            q = _QUEUES[key] = FeatureQueue(ds)
            FeatureQueue.warm_up()
    return q
