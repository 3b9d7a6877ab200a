"""Beat-grid corrections: pure functions from one :class:`BeatGrid` to a new one.

Detected grids go wrong on ballroom music in known ways: the tempo octave (twice
or half the counted beats), the phase (off by half a beat), a missed or spurious
beat, or a region tracked at the wrong tempo. Each operation here fixes one of
them and returns a new grid; the detected grid is never changed (the corrected
one is stored beside it, see :mod:`choreo.dataset.music.pipeline`). Beat indices and
bar positions follow :mod:`choreo.dataset.timebase`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from choreo.dataset.timebase import beat_times_tempo_bpm


@dataclass(frozen=True)
class BeatGrid:
    """Beat times with their positions in the bar."""

    times_s: np.ndarray  # (n,) strictly increasing [s]
    beat_in_bar: np.ndarray  # (n,) 1..beats_per_bar, 1 = downbeat; all 0 when bars are unknown
    beats_per_bar: int

    def __post_init__(self) -> None:
        t = np.asarray(self.times_s, dtype=float)
        b = np.asarray(self.beat_in_bar, dtype=np.int64)
        if t.ndim != 1 or b.shape != t.shape:
            raise ValueError(f"times and bar positions must be 1-d of one length, got {t.shape} and {b.shape}")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            k = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise ValueError(
                f"beat times must increase: beat {k + 1} at {t[k + 1]:.3f} s is not after beat {k} at {t[k]:.3f} s"
            )
        if self.beats_per_bar < 1:
            raise ValueError(f"beats per bar must be at least 1, got {self.beats_per_bar}")
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "beat_in_bar", b)

    def __len__(self) -> int:
        return int(self.times_s.size)

    @property
    def has_bars(self) -> bool:
        return bool(self.beat_in_bar.size) and bool(self.beat_in_bar.min() >= 1)

    @property
    def bar_index(self) -> np.ndarray:
        """(n,) bar of each beat from 0; beats before the first downbeat are bar 0 (a pickup)."""
        if not self.has_bars:
            return np.full(self.times_s.shape, -1, dtype=np.int64)
        return (np.arange(len(self)) + int(self.beat_in_bar[0]) - 1) // self.beats_per_bar

    def period_s(self) -> float:
        """Median beat period [s]."""
        if len(self) < 2:
            raise ValueError("a grid needs at least two beats to have a period")
        return float(np.median(np.diff(self.times_s)))

    def tempo_bpm(self) -> float:
        """Tempo of the median period [bpm] (see :func:`choreo.dataset.timebase.beat_times_tempo_bpm`)."""
        self.period_s()  # the grid's own error for fewer than two beats
        return beat_times_tempo_bpm(self.times_s)

    def equals(self, other: "BeatGrid", atol_s: float = 1e-9) -> bool:
        return (
            len(self) == len(other)
            and self.beats_per_bar == other.beats_per_bar
            and bool(np.allclose(self.times_s, other.times_s, atol=atol_s, rtol=0))
            and bool(np.array_equal(self.beat_in_bar, other.beat_in_bar))
        )


def _relabel(n: int, first: int, beats_per_bar: int, known: bool) -> np.ndarray:
    """Bar positions counting on from ``first`` (1-based) for ``n`` beats."""
    if not known or n == 0:
        return np.zeros(n, dtype=np.int64)
    return ((np.arange(n) + first - 1) % beats_per_bar + 1).astype(np.int64)


def halve(grid: BeatGrid, keep: int = 0) -> BeatGrid:
    """Half the tempo: keep every other beat, starting with beat ``keep`` (0 or 1).

    Fixes a grid tracked at twice the counted tempo. Bar positions count on from
    the first kept beat's (as in every operation that changes the tempo); fix the
    downbeat afterwards with :func:`shift_bars` if needed.
    """
    if keep not in (0, 1):
        raise ValueError(f"keep must be 0 or 1, got {keep}")
    t = grid.times_s[keep::2]
    first = int(grid.beat_in_bar[keep]) if grid.has_bars and len(grid) > keep else 1
    return BeatGrid(t, _relabel(len(t), first, grid.beats_per_bar, grid.has_bars), grid.beats_per_bar)


def double(grid: BeatGrid) -> BeatGrid:
    """Twice the tempo: a beat halfway between every pair of neighbours.

    Fixes a grid tracked at half the counted tempo. ``halve(double(g))`` is ``g``.
    """
    t = grid.times_s
    if t.size < 2:
        return grid
    out = np.empty(2 * t.size - 1)
    out[0::2] = t
    out[1::2] = (t[:-1] + t[1:]) / 2
    first = int(grid.beat_in_bar[0]) if grid.has_bars else 1
    return BeatGrid(out, _relabel(out.size, first, grid.beats_per_bar, grid.has_bars), grid.beats_per_bar)


def shift_bars(grid: BeatGrid, k: int) -> BeatGrid:
    """Move the bar lines by ``k`` beats (the downbeat moves ``k`` beats later); times stay.

    Fixes a grid whose downbeats are on the wrong beat of the bar.
    """
    if not grid.has_bars:
        raise ValueError("this grid has no bar positions to shift; set beats per bar first")
    first = (int(grid.beat_in_bar[0]) - 1 - k) % grid.beats_per_bar + 1
    return BeatGrid(grid.times_s, _relabel(len(grid), first, grid.beats_per_bar, True), grid.beats_per_bar)


def shift_phase(grid: BeatGrid, fraction: float) -> BeatGrid:
    """Move every beat by ``fraction`` of its local period (0.5: off by half a beat).

    Each beat moves towards its next neighbour (its previous one for negative
    fractions); the edge beats use the nearest period. ``|fraction| < 1``.
    """
    if not -1 < fraction < 1:
        raise ValueError(f"phase shift must be a fraction of a beat in (-1, 1), got {fraction}")
    t = grid.times_s
    if t.size < 2:
        raise ValueError("a grid needs at least two beats to shift its phase")
    periods = np.diff(t)
    if fraction >= 0:
        step = np.append(periods, periods[-1])
    else:
        step = np.insert(periods, 0, periods[0])
    moved = t + fraction * step
    keep = moved >= 0
    return BeatGrid(moved[keep], grid.beat_in_bar[keep], grid.beats_per_bar)


def insert_beat(grid: BeatGrid, time_s: float) -> BeatGrid:
    """Add a missed beat at ``time_s``; bar positions after it count on."""
    t = grid.times_s
    if np.any(np.isclose(t, time_s, atol=1e-3)):
        raise ValueError(f"there is already a beat at {time_s:.3f} s")
    if time_s < 0:
        raise ValueError(f"a beat cannot be before the audio starts, got {time_s:.3f} s")
    i = int(np.searchsorted(t, time_s))
    out = np.insert(t, i, time_s)
    if not grid.has_bars:
        return BeatGrid(out, np.zeros(out.size, dtype=np.int64), grid.beats_per_bar)
    first = int(grid.beat_in_bar[0]) if i > 0 else (int(grid.beat_in_bar[0]) - 2) % grid.beats_per_bar + 1
    return BeatGrid(out, _relabel(out.size, first, grid.beats_per_bar, True), grid.beats_per_bar)


def delete_beat(grid: BeatGrid, index: int) -> BeatGrid:
    """Remove a spurious beat; bar positions after it count on. ``delete_beat(insert_beat(g, t), i)`` is ``g``."""
    if not 0 <= index < len(grid):
        raise ValueError(f"beat index {index} is outside the grid's {len(grid)} beats")
    out = np.delete(grid.times_s, index)
    if not grid.has_bars:
        return BeatGrid(out, np.zeros(out.size, dtype=np.int64), grid.beats_per_bar)
    first = int(grid.beat_in_bar[0]) if index > 0 else int(grid.beat_in_bar[1 % len(grid)]) if len(grid) > 1 else 1
    return BeatGrid(out, _relabel(out.size, first, grid.beats_per_bar, True), grid.beats_per_bar)


def retrack_region(
    grid: BeatGrid,
    beat_activation: np.ndarray,
    fps: float,
    start_s: float,
    end_s: float,
    min_bpm: float,
    max_bpm: float,
) -> BeatGrid:
    """Re-run the DBN beat tracker on ``[start_s, end_s)`` with another tempo range and splice it in.

    ``beat_activation`` is the track's (n,) beat activation at ``fps``. Beats of
    the old grid inside the region are replaced; bar positions count on from the
    first beat.
    """
    from madmom.features.beats import DBNBeatTrackingProcessor

    if not 0 <= start_s < end_s:
        raise ValueError(f"region must satisfy 0 <= start < end, got [{start_s}, {end_s}) s")
    if not 0 < min_bpm < max_bpm:
        raise ValueError(f"tempo range must satisfy 0 < min < max, got {min_bpm}-{max_bpm} bpm")
    a, b = int(round(start_s * fps)), min(int(round(end_s * fps)), len(beat_activation))
    if b - a < 2 * fps:
        raise ValueError(
            f"region [{start_s:.2f}, {end_s:.2f}) s is too short to track (at least 2 s of activation needed)"
        )
    new = (
        DBNBeatTrackingProcessor(min_bpm=min_bpm, max_bpm=max_bpm, fps=fps)(
            np.asarray(beat_activation[a:b], dtype=np.float32)
        )
        + a / fps
    )
    new = new[(new >= start_s) & (new < end_s)]
    t = grid.times_s
    out = np.concatenate([t[t < start_s], new, t[t >= end_s]])
    out = np.unique(np.round(out, 6))
    first = int(grid.beat_in_bar[0]) if grid.has_bars else 1
    return BeatGrid(out, _relabel(out.size, first, grid.beats_per_bar, grid.has_bars), grid.beats_per_bar)
