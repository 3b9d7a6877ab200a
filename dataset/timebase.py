"""Time bases, beat indices and spans: the conventions every table and tool uses.

This is the one place these conventions are defined; other modules refer here.

Seconds
    Columns ending in ``_s`` are seconds from the first sample of the audio file
    (float). ``duration_s`` of a track is the length of the *decoded* audio.

Music frames (release)
    The ChoreoNet release counts music time in frames at ``RELEASE_MUSIC_FPS`` = 25
    frames per second: frame ``n`` starts at ``n / 25`` s. A dance's ``start_pos``
    is the frame where its first CAU starts and ``end_pos`` the frame where its
    last CAU ends. Datasets store seconds (``start_s``, ``end_s``); the release
    format is converted at the boundary by :func:`music_frame_to_s` and
    :func:`s_to_music_frame`, which round-trip every integer frame exactly.

Feature frames
    Frame-wise features carry their own rate in ``*_fps`` (madmom activations at
    100 fps, deep chroma at 10 fps): frame ``n`` is at ``n / fps`` s.

Mocap frames
    ``start_frame`` / ``end_frame`` of a clip index the frames *stored* in its C3D
    file: 0 is the first stored frame, whatever the file header's ``first_frame``
    says. They are counted at the file's own ``frame_rate_hz`` (80 in the
    release) and may be fractional (the release has ``1205.2``); they are kept
    exactly as given. Time within the file is ``frame / frame_rate_hz``.

Spans
    Every span is half-open, ``[start, end)``, with ``end > start``. Its length is
    ``end - start``. Two spans overlap when ``a.start < b.end and b.start < a.end``;
    spans that only touch (``a.end == b.start``) are contiguous, not overlapping.

Dance beats
    A choreography counts beats from its own first beat, dance beat 0, which
    sounds at the choreography's ``start_s``. Step ``k`` occupies dance beats
    ``[start_beat_k, start_beat_k + n_beats_k)``. Steps are contiguous: the first
    starts at 0 and ``start_beat_{k+1} = start_beat_k + n_beats_k``. Waiting is
    never a gap: it is an explicit ``NIL`` step of one beat. The dance's beat
    budget is ``sum(n_beats)``.

Grid beats
    A beat grid is the ordered list of a track's beat times ``time_s[i]``, with
    grid beat index ``i`` from 0. Grid beat ``i`` spans ``[time_s[i], time_s[i+1])``.
    A choreography's ``grid_offset_beat`` ``g`` (once aligned to a grid) puts
    dance beat ``b`` on grid beat ``g + b``. Bars: ``bar_index`` counts bars from
    0 and ``beat_in_bar`` counts from 1 (1 is the downbeat). Which grid applies
    and where a dance sits on it: :mod:`choreo.dataset.music.placement`.

Tempo
    A run of beat times has the tempo of its median period
    (:func:`beat_times_tempo_bpm`); a dance's steps imply the tempo of their beat
    budget over its span (:func:`implied_tempo_bpm`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

RELEASE_MUSIC_FPS = 25
"""Music frame rate of the ChoreoNet release's ``start_pos`` / ``end_pos`` [fps]."""

RELEASE_MOCAP_FPS = 80.0
"""Frame rate of the release's motion capture, stated by the release [fps]."""

MIN_AUDIO_S = 10.0
"""ChoreoNet's music window [s]: shorter audio is reported by the validator and refused by the model."""


def music_frame_to_s(frame: int, fps: int = RELEASE_MUSIC_FPS) -> float:
    """Seconds at the start of music frame ``frame`` [s]."""
    if fps <= 0:
        raise ValueError(f"music frame rate must be positive, got {fps} fps")
    return frame / fps


def s_to_music_frame(time_s: float, fps: int = RELEASE_MUSIC_FPS) -> int:
    """Nearest music frame to ``time_s``; exact inverse of :func:`music_frame_to_s`."""
    if fps <= 0:
        raise ValueError(f"music frame rate must be positive, got {fps} fps")
    if not math.isfinite(time_s):
        raise ValueError(f"time must be finite, got {time_s!r} s")
    return int(round(time_s * fps))


def mocap_frame_to_s(frame: float, frame_rate_hz: float) -> float:
    """Seconds from the first stored frame of a C3D file to ``frame`` [s]."""
    if not frame_rate_hz > 0:
        raise ValueError(f"mocap frame rate must be positive, got {frame_rate_hz} Hz")
    return frame / frame_rate_hz


@dataclass(frozen=True)
class Span:
    """A half-open interval ``[start, end)`` in one time base (see module docstring)."""

    start: float
    end: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start) and math.isfinite(self.end)):
            raise ValueError(f"span bounds must be finite, got [{self.start}, {self.end})")
        if not self.end > self.start:
            raise ValueError(f"span end must be after its start, got [{self.start}, {self.end})")

    @property
    def length(self) -> float:
        return self.end - self.start

    def contains(self, x: float) -> bool:
        return self.start <= x < self.end

    def overlaps(self, other: "Span") -> bool:
        return self.start < other.end and other.start < self.end

    def touches(self, other: "Span") -> bool:
        return self.end == other.start or other.end == self.start


def step_start_beats(n_beats: Sequence[int] | np.ndarray) -> np.ndarray:
    """Start dance beat of each step, given each step's beat count.

    ``[12, 3, 3] -> [0, 12, 15]``. Raises ``ValueError`` for a count below 1.
    """
    counts = np.asarray(n_beats, dtype=np.int64)
    if counts.ndim != 1:
        raise ValueError(f"beat counts must be one-dimensional, got shape {counts.shape}")
    if counts.size and counts.min() < 1:
        bad = int(np.flatnonzero(counts < 1)[0])
        raise ValueError(f"step {bad} lasts {counts[bad]} beats; every step lasts at least 1 beat")
    starts = np.zeros_like(counts)
    if counts.size:
        np.cumsum(counts[:-1], out=starts[1:])
    return starts


def beat_budget(n_beats: Iterable[int]) -> int:
    """Total dance beats of a step sequence (the dance's beat budget)."""
    return int(sum(int(b) for b in n_beats))


def step_at_beat(start_beats: Sequence[int] | np.ndarray, n_beats: Sequence[int], beat: int) -> int | None:
    """Index of the step occupying dance beat ``beat``, or ``None`` outside the dance."""
    starts = np.asarray(start_beats, dtype=np.int64)
    if starts.size == 0 or beat < 0:
        return None
    k = int(np.searchsorted(starts, beat, side="right")) - 1
    if k < 0 or beat >= starts[k] + int(n_beats[k]):
        return None
    return k


def implied_tempo_bpm(n_beats: float, duration_s: float) -> float:
    """Tempo that fits ``n_beats`` beats into ``duration_s`` seconds [bpm]."""
    if not duration_s > 0:
        raise ValueError(f"duration must be positive to imply a tempo, got {duration_s} s")
    return 60.0 * n_beats / duration_s


def beat_times_tempo_bpm(beat_times_s: Sequence[float] | np.ndarray) -> float:
    """Tempo of a run of beat times, from their median period [bpm] (robust to a missed or spurious beat)."""
    t = np.asarray(beat_times_s, dtype=float)
    if t.size < 2:
        raise ValueError(f"a tempo needs at least two beat times, got {t.size}")
    return 60.0 / float(np.median(np.diff(t)))


def beat_period_s(tempo_bpm: float) -> float:
    """Time between two beats at ``tempo_bpm`` [s]."""
    if not tempo_bpm > 0:
        raise ValueError(f"tempo must be positive, got {tempo_bpm} bpm")
    return 60.0 / tempo_bpm
