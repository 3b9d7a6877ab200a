"""Placing a dance's steps on a beat grid, and how well they fit.

A dance gives its start time and each step's beats (see :mod:`dataset.timebase`).
Its first beat is snapped to the nearest grid beat, and the steps are laid beat
by beat from there. The fit is measured three ways: the start's offset from the
nearest beat, the beats the steps need against the grid beats in the annotated
span, and where the last step lands against the end of the grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Alignment:
    start_s: float
    nearest_beat: int  # grid beat the dance starts on
    start_offset_s: float  # start_s minus that beat's time
    start_offset_beats: float  # the same in beats of the local period
    need_beats: int  # the dance's beat budget
    grid_beats_in_span: int  # grid beats in the annotated span [start_s, end_s), each counted at its centre
    placed_end_beat: int  # nearest_beat + need_beats
    grid_length: int
    period_s: float

    @property
    def budget_ratio(self) -> float:
        return self.need_beats / self.grid_beats_in_span if self.grid_beats_in_span else float("inf")

    @property
    def beats_beyond_grid(self) -> int:
        return max(0, self.placed_end_beat - self.grid_length)


def align_dance(start_s: float, end_s: float | None, need_beats: int, grid_times_s: np.ndarray) -> Alignment:
    """Snap a dance to ``grid_times_s`` (n,) [s] and measure its fit."""
    t = np.asarray(grid_times_s, dtype=float)
    if t.size < 2:
        raise ValueError(f"a grid needs at least two beats to align to, got {t.size}")
    k = int(np.clip(np.searchsorted(t, start_s), 1, t.size - 1))
    k = k - 1 if abs(t[k - 1] - start_s) <= abs(t[k] - start_s) else k
    local = float(t[min(k + 1, t.size - 1)] - t[max(k - 1, 0)]) / (2 if 0 < k < t.size - 1 else 1)
    period = float(np.median(np.diff(t)))
    offset = float(start_s - t[k])
    if end_s is not None:
        half = period / 2
        in_span = int(((t >= start_s - half) & (t < end_s - half)).sum())
    else:
        in_span = 0
    return Alignment(start_s, k, offset, offset / local if local > 0 else 0.0, int(need_beats), in_span, k + int(need_beats), int(t.size), period)
