"""Probing audio and C3D files (I/O layer): what a file holds, or a clear error naming it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class MediaError(Exception):
    """A file that is not usable audio or C3D; the message names the file."""


@dataclass(frozen=True)
class AudioInfo:
    sample_rate_hz: int
    n_channels: int
    header_duration_s: float
    duration_s: float  # length of the decoded samples


# How the audio formats the toolkit reads begin (MP3 with an ID3 tag, WAV, FLAC, OGG); an MP3 without a tag begins
# with a frame's 11-bit sync (see audio_format).
AUDIO_MAGIC = (
    (b"ID3", "MP3"),
    (b"RIFF", "WAV"),
    (b"fLaC", "FLAC"),
    (b"OggS", "OGG"),
)


def audio_format(head: bytes) -> str | None:
    """The format a file beginning with ``head`` claims to be (MP3, WAV, FLAC, OGG), or None."""
    fmt = next((f for magic, f in AUDIO_MAGIC if head.startswith(magic)), None)
    if fmt is None and len(head) >= 2 and head[0] == 0xFF and head[1] & 0xE0 == 0xE0:
        fmt = "MP3"  # an MPEG audio frame: 0xFFF.. for MPEG-1/2 (with or without CRC), 0xFFE.. for MPEG-2.5
    return fmt


def not_audio_reason(head: bytes) -> str | None:
    """Why a file that begins with ``head`` cannot be audio ("not an audio file (...)"); None when it might be."""
    if audio_format(head) is not None:
        return None
    head = head[:12]
    looks = "text" if all(32 <= b < 127 or b in (9, 10, 13) for b in head) else "binary data"
    return f"not an audio file (it begins with {looks} {head!r}, not an MP3, WAV, FLAC or OGG header)"


def _check_audio_path(path: Path) -> None:
    """Before the decoder: a path that is not there, a folder, or text is said as such (libsndfile would say "System
    error", and its MP3 decoder prints resync notes over a text file)."""
    p = Path(path)
    if not p.exists():
        raise MediaError(f"{path}: no such file")
    if p.is_dir():
        raise MediaError(f"{path}: is a folder, not an audio file")
    try:
        with open(p, "rb") as fh:
            head = fh.read(12)
    except OSError as exc:
        raise MediaError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    why = not_audio_reason(head)
    if why and (not head or why.startswith("not an audio file (it begins with text")):
        raise MediaError(f"{path}: {why}" if head else f"{path}: empty file, not audio")


def _wav_declared_frames(path: Path) -> int | None:
    """The frames a WAV file's ``data`` chunk declares (libsndfile reports those present, so a cut WAV looks whole);
    None for other files, or a size left open by a streaming writer."""
    import struct

    try:
        with open(path, "rb") as fh:
            if fh.read(12)[8:12] != b"WAVE":
                return None
            block_align = None
            while len(hdr := fh.read(8)) == 8:
                cid, size = hdr[:4], struct.unpack("<I", hdr[4:])[0]
                if cid == b"fmt ":
                    fmt = fh.read(size)
                    block_align = struct.unpack("<H", fmt[12:14])[0] if len(fmt) >= 14 else None
                    fh.seek(size % 2, 1)
                elif cid == b"data":
                    # 0, and sizes near 2 or 4 GiB, are what streaming writers leave when they cannot seek back
                    # (sox 0x7ffff000, arecord 0x80000000, others 0xffffffff): the length is not known
                    if not block_align or size == 0 or size >= 0x7FFF0000:
                        return None
                    return size // block_align
                else:
                    fh.seek(size + size % 2, 1)
    except OSError:
        return None
    return None


def probe_audio(path: Path, decode: bool = True) -> AudioInfo:
    """Header facts of an audio file and, with ``decode``, the length it really decodes to.

    Decoding counts samples block by block, so memory stays small on long files.
    """
    import soundfile as sf

    _check_audio_path(path)
    try:
        info = sf.info(str(path))
    except (sf.LibsndfileError, RuntimeError, TypeError) as exc:
        raise MediaError(f"{path}: not a readable audio file ({exc})") from None
    if info.samplerate <= 0 or info.channels <= 0:
        raise MediaError(f"{path}: audio header reports {info.samplerate} Hz and {info.channels} channels")
    frames = max(info.frames, _wav_declared_frames(Path(path)) or 0)
    header_s = float(frames) / info.samplerate if frames > 0 else float("nan")
    # without decoding, the length is what the decoder reports present (a cut WAV's header would overstate it)
    decoded_s = float(info.frames) / info.samplerate if info.frames > 0 else float("nan")
    if decode:
        n = 0
        try:
            # Read until the decoder returns nothing: sf.blocks() trusts the header's
            # frame count and pads a truncated MP3 up to it, hiding the truncation.
            with sf.SoundFile(str(path)) as fh:
                while (got := fh.read(1 << 16, dtype="float32", always_2d=True).shape[0]) > 0:
                    n += got
        except (sf.LibsndfileError, RuntimeError) as exc:
            raise MediaError(f"{path}: audio stops decoding after {n / info.samplerate:.2f} s ({exc})") from None
        decoded_s = n / info.samplerate
    if decoded_s <= 0 or math.isnan(decoded_s):
        raise MediaError(f"{path}: audio holds no samples")
    return AudioInfo(info.samplerate, info.channels, header_s if header_s > 0 else decoded_s, decoded_s)


def decode_audio(path: Path) -> tuple[np.ndarray, int]:
    """All samples of an audio file, (n, channels) float32, and the sample rate [Hz]."""
    _check_audio_path(path)
    return _decode(str(path), path)


def decode_audio_bytes(data: bytes, name: str) -> tuple[np.ndarray, int]:
    """As :func:`decode_audio`, from the file's bytes (read from a URL, say); ``name`` names it in errors."""
    import io

    return _decode(io.BytesIO(data), name)


def _decode(source, path) -> tuple[np.ndarray, int]:
    import soundfile as sf

    try:
        with sf.SoundFile(source) as fh:
            rate = fh.samplerate
            blocks = []
            # Read until the decoder stops (see probe_audio): truncated files give what decodes.
            while (block := fh.read(1 << 18, dtype="float32", always_2d=True)).shape[0] > 0:
                blocks.append(block)
    except (sf.LibsndfileError, RuntimeError, TypeError) as exc:
        raise MediaError(f"{path}: not a readable audio file ({exc})") from None
    if not blocks:
        raise MediaError(f"{path}: audio holds no samples")
    return np.concatenate(blocks), int(rate)


@dataclass(frozen=True)
class C3dInfo:
    frame_rate_hz: float
    n_frames: int
    first_frame: int
    n_markers: int
    units: str
    labels: tuple[str, ...]


def probe_c3d(path: Path) -> C3dInfo:
    """Point facts of a C3D file, read by the toolkit's one C3D reader (:func:`choreo.dataset.mocap.io.read_c3d`)."""
    from choreo.dataset.mocap.io import MocapError, read_c3d

    try:
        d = read_c3d(path)
    except MocapError as exc:
        raise MediaError(str(exc)) from None
    return C3dInfo(d.frame_rate_hz, d.n_frames, d.first_frame, d.n_markers, d.units, d.raw_labels)
