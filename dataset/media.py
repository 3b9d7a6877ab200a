"""Probing audio and C3D files (I/O layer): what a file holds, or a clear error naming it.

Every audio file is opened for decoding by :func:`open_audio`, which also words what the C decoder prints
while opening it as the toolkit's own note (see there).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


class MediaError(Exception):
    """A file that is not usable audio or C3D; the message names the file."""


@dataclass(frozen=True)
class AudioInfo:
    sample_rate_hz: int
    n_channels: int
    header_duration_s: float
    duration_s: float  # length of the decoded samples
    notes: tuple[str, ...] = ()  # what the decoder noticed while opening the file, in the toolkit's words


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


# libsndfile's MP3 decoder (mpg123) prints this, unprefixed, on every open of an MP3 whose Xing/Info header
# counts a stream size more than 1% off the file's: a file cut short (the release's music/T/7.mp3) or added to.
_XING_SIZE_MESSAGE = b"Xing stream size off by more than 1%"
_FD2_LOCK = threading.Lock()  # file descriptor 2 is the process's: one capture at a time


def open_audio(source: Any, name: Any) -> tuple[Any, list[str]]:
    """A soundfile handle on ``source`` (a path or a file object) and the notes the decoder gave on opening it.

    The C decoder prints some findings straight to file descriptor 2, where they reach the terminal as text
    that names no file (``Warning: Xing stream size off by more than 1%, fuzzy seeking ...``), once per open.
    The open runs with that descriptor captured: a message the toolkit knows becomes a note in its own words,
    naming ``name`` (the file, in messages); anything else captured (another thread's output) is passed on
    unchanged. Raises the decoder's errors (soundfile.LibsndfileError, RuntimeError, TypeError).
    """
    import soundfile as sf

    def attempt() -> tuple[Any, Exception | None]:
        try:
            return sf.SoundFile(source), None
        except (sf.LibsndfileError, RuntimeError, TypeError) as exc:
            return None, exc

    (fh, error), printed = _stderr_captured(attempt)
    notes = [_xing_note(source, name)] if _XING_SIZE_MESSAGE in printed else []
    rest = b"".join(line for line in printed.splitlines(keepends=True) if _XING_SIZE_MESSAGE not in line)
    if rest:
        with contextlib.suppress(OSError):
            os.write(2, rest)
    if error is not None:
        raise error
    return fh, notes


def _stderr_captured(fn: Any) -> tuple[Any, bytes]:
    """``fn()`` and what was written on file descriptor 2 while it ran (into a temporary file: a pipe could fill)."""
    with _FD2_LOCK:
        _flush_stderr()  # what Python wrote before stays before
        try:
            saved = os.dup(2)
        except OSError:  # no descriptor 2 (a process started without one): nothing to capture
            return fn(), b""
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 2)
            try:
                result = fn()
            finally:
                _flush_stderr()
                os.dup2(saved, 2)
                os.close(saved)
            tmp.seek(0)
            return result, tmp.read()


def _flush_stderr() -> None:
    with contextlib.suppress(AttributeError, OSError, ValueError):  # none, closed, or a closed pipe
        sys.stderr.flush()


def _xing_note(source: Any, name: Any) -> str:
    """The decoder's "Xing stream size off by more than 1%", said with both sizes where they can be read."""
    sizes = None
    try:
        if isinstance(source, (str, os.PathLike)):
            with open(source, "rb") as fh:
                sizes = _xing_sizes(fh)
        else:  # a file object the decoder is reading: put it back where the decoder left it
            pos = source.tell()
            try:
                sizes = _xing_sizes(source)
            finally:
                source.seek(pos)
    except (OSError, AttributeError, ValueError):
        pass
    if sizes is None:
        what = "its Xing header counts a stream size more than 1% off the file's size (cut short, or added to?)"
    else:
        stated, held = sizes
        what = (
            f"its Xing header counts {stated} bytes of MP3 stream but the file holds {held} ({held / stated:.0%}): "
            f"probably {'cut short' if held < stated else 'added to'}"
        )
    return f"{name}: {what}; its length is measured by decoding it, not taken from the header"


def _xing_sizes(fh: Any) -> tuple[int, int] | None:
    """(bytes the MP3's Xing/Info header states, bytes of the file after its ID3v2 tag), or None if not stated."""
    fh.seek(0)
    head = fh.read(10)
    start = 0
    if len(head) == 10 and head[:3] == b"ID3":  # an ID3v2 tag: its size in 7-bit bytes, a footer flag
        size = (head[6] & 0x7F) << 21 | (head[7] & 0x7F) << 14 | (head[8] & 0x7F) << 7 | (head[9] & 0x7F)
        start = 10 + size + (10 if head[5] & 0x10 else 0)
    held = fh.seek(0, os.SEEK_END) - start
    fh.seek(start)
    frame = fh.read(192)  # the Xing/Info header sits after the first frame's side information
    at = max(frame.find(b"Xing"), frame.find(b"Info"))
    if at < 0 or len(frame) < at + 16:
        return None
    flags = int.from_bytes(frame[at + 4 : at + 8], "big")
    if not flags & 0x2:  # no byte count
        return None
    pos = at + 8 + (4 if flags & 0x1 else 0)  # after the frame count, when there is one
    stated = int.from_bytes(frame[pos : pos + 4], "big")
    return (stated, held) if stated > 0 else None


def probe_audio(path: Path, decode: bool = True) -> AudioInfo:
    """Header facts of an audio file and, with ``decode``, the length it really decodes to.

    Decoding counts samples block by block, so memory stays small on long files.
    """
    import soundfile as sf

    _check_audio_path(path)
    try:
        fh, notes = open_audio(str(path), path)
    except (sf.LibsndfileError, RuntimeError, TypeError) as exc:
        raise MediaError(f"{path}: not a readable audio file ({exc})") from None
    with fh:
        rate, channels, stated_frames = fh.samplerate, fh.channels, fh.frames
        if rate <= 0 or channels <= 0:
            raise MediaError(f"{path}: audio header reports {rate} Hz and {channels} channels")
        frames = max(stated_frames, _wav_declared_frames(Path(path)) or 0)
        header_s = float(frames) / rate if frames > 0 else float("nan")
        # without decoding, the length is what the decoder reports present (a cut WAV's header would overstate it)
        decoded_s = float(stated_frames) / rate if stated_frames > 0 else float("nan")
        if decode:
            n = 0
            try:
                # Read until the decoder returns nothing: sf.blocks() trusts the header's
                # frame count and pads a truncated MP3 up to it, hiding the truncation.
                while (got := fh.read(1 << 16, dtype="float32", always_2d=True).shape[0]) > 0:
                    n += got
            except (sf.LibsndfileError, RuntimeError) as exc:
                raise MediaError(f"{path}: audio stops decoding after {n / rate:.2f} s ({exc})") from None
            decoded_s = n / rate
    if decoded_s <= 0 or math.isnan(decoded_s):
        raise MediaError(f"{path}: audio holds no samples")
    return AudioInfo(rate, channels, header_s if header_s > 0 else decoded_s, decoded_s, tuple(notes))


def decode_audio(path: Path, notes: list[str] | None = None) -> tuple[np.ndarray, int]:
    """All samples of an audio file, (n, channels) float32, and the sample rate [Hz].

    What the decoder noticed (see :func:`open_audio`) is appended to ``notes`` when given.
    """
    _check_audio_path(path)
    return _decode(str(path), path, notes)


def decode_audio_bytes(data: bytes, name: str, notes: list[str] | None = None) -> tuple[np.ndarray, int]:
    """As :func:`decode_audio`, from the file's bytes (read from a URL, say); ``name`` names it in errors."""
    import io

    return _decode(io.BytesIO(data), name, notes)


def _decode(source, path, notes: list[str] | None) -> tuple[np.ndarray, int]:
    import soundfile as sf

    try:
        fh, said = open_audio(source, path)
        if notes is not None:
            notes += said
        with fh:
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
