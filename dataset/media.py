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


def probe_audio(path: Path, decode: bool = True) -> AudioInfo:
    """Header facts of an audio file and, with ``decode``, the length it really decodes to.

    Decoding counts samples block by block, so memory stays small on long files.
    """
    import soundfile as sf

    try:
        info = sf.info(str(path))
    except (sf.LibsndfileError, RuntimeError, TypeError) as exc:
        raise MediaError(f"{path}: not a readable audio file ({exc})") from None
    if info.samplerate <= 0 or info.channels <= 0:
        raise MediaError(f"{path}: audio header reports {info.samplerate} Hz and {info.channels} channels")
    header_s = float(info.frames) / info.samplerate if info.frames > 0 else float("nan")
    decoded_s = header_s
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
