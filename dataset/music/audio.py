"""A track's audio read for display and playback (I/O layer): its RMS envelope and browser-ready bytes.

Both read the file block by block, so a long track never sits in memory whole
(a 5-minute stereo track would be over 100 MB as float32). The annotator app
caches their results; a script can call them directly.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from choreo.dataset.media import MediaError, open_audio
from choreo.dataset.music.figure import ENVELOPE_FPS


def file_envelope(path: Path) -> np.ndarray:
    """(n,) RMS envelope at ``ENVELOPE_FPS`` of the audio file at ``path`` (the mono mix); MediaError if unreadable."""
    import soundfile as sf

    out: list[np.ndarray] = []
    try:
        fh, _ = open_audio(str(path), path)  # its notes are validate's and the importer's to give
        with fh:
            hop = max(1, int(fh.samplerate // ENVELOPE_FPS))
            while (block := fh.read(hop * 4096, dtype="float32", always_2d=True)).shape[0] > 0:
                x = block.mean(axis=1)
                n = len(x) // hop
                if n:
                    out.append(np.sqrt(np.mean(x[: n * hop].reshape(n, hop) ** 2, axis=1)))
    except (sf.LibsndfileError, RuntimeError) as exc:
        raise MediaError(f"{path}: not a readable audio file ({exc})") from None
    return np.concatenate(out) if out else np.zeros(0, dtype=np.float32)


def browser_audio(path: Path) -> tuple[bytes, str]:
    """(bytes, mime type) of the audio file at ``path`` for a browser's player (WAV or FLAC as Ogg Vorbis).

    A player fetches its file with the page: a 5-minute WAV is 13 MB, its Vorbis
    about a tenth. Other formats are already compressed and go as they are.
    Written block by block (one large write crashes libsndfile 1.2).
    """
    import soundfile as sf

    path = Path(path)
    suffix = path.suffix.lower()
    mime = {".mp3": "audio/mpeg", ".wav": "audio/wav", ".flac": "audio/flac", ".ogg": "audio/ogg"}.get(
        suffix, "audio/mpeg"
    )
    if suffix not in (".wav", ".flac"):
        return path.read_bytes(), mime
    out = io.BytesIO()
    try:
        with (
            sf.SoundFile(str(path)) as fh,
            sf.SoundFile(out, "w", fh.samplerate, min(fh.channels, 2), format="OGG", subtype="VORBIS") as enc,
        ):
            while (block := fh.read(fh.samplerate, dtype="float32", always_2d=True)).shape[0] > 0:
                enc.write(block[:, :2])
    except (sf.LibsndfileError, RuntimeError):  # an encoder refusing it: the browser still plays the original
        return path.read_bytes(), mime
    return out.getvalue(), "audio/ogg"
