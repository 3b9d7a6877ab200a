"""Placing a dance's steps on a beat grid, and how well they fit.

A dance gives its start time and each step's beats (see :mod:`choreo.dataset.timebase`).
Its first beat is snapped to the nearest grid beat (:func:`choreo.dataset.music.placement.nearest_beat`),
and the steps are laid beat by beat from there. The fit is measured three ways: the start's offset from the
nearest beat, the beats the steps need against the grid beats in the annotated
span, and where the last step lands against the end of the grid.

Which start offsets deserve a warning
-------------------------------------
Measured on the ChoreoNet release with its detected grids (the 47 dances with
audio; ``python benchmarks/start_offsets.py DS`` prints the table):

- 31 start inside the grid (or within half a beat of its first beat). Their
  offsets from the nearest beat spread evenly over -0.5..+0.5 beat (1 to 5 per
  tenth of a beat; 17 are more than a quarter beat off): the release's start
  times are not beat-precise, so an offset under half a beat says nothing about
  the dance, and the nearest beat is what the annotator meant.
- 16 start more than half a beat before the first detected beat, 15 of them at
  0.0 s (12 Waltz, 3 Tango; DANCE_C_6 at 0.72 s), 0.5 to 4.8 beats early. For 14
  the steps fit the grid counted from that first beat (the budget tolerance
  below): the annotation starts with the file, not with the music. The other two
  (DANCE_T_5, DANCE_T_7) need 2.2x and 2.6x the grid's beats, a tempo octave and
  a truncated file: there the start cannot be placed at all.

So :attr:`Alignment.start_fit` is

- ``on_beat``: within a quarter beat of a grid beat; nothing to report.
- ``between_beats``: inside the grid (or within half a beat of its ends), more
  than a quarter beat from a beat; information.
- ``outside_fits``: more than half a beat before the first beat (or after the
  last) and the steps fit the grid from that beat; information.
- ``outside_unfit``: the same, but the steps do not fit from there: the start
  cannot be placed on the grid, which deserves a warning.

"Fit" is the budget test of ``time.grid_budget`` (:attr:`Alignment.budget_fits`)
when the dance has an end time, else that the steps end inside the grid. The
validator reports ``between_beats`` and ``outside_fits`` as ``align.start_offset``
(info) and ``outside_unfit`` as ``align.start_off_grid`` (warning); on the release
that is 31 infos and 2 warnings where a quarter-beat threshold gave 33 warnings.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from choreo.dataset.music.placement import nearest_beat

ON_BEAT_BEATS = 0.25  # a start this close to a grid beat is on it
OUTSIDE_GRID_BEATS = 0.5  # past half a beat before the first beat (or after the last), no beat is "nearest"
BUDGET_TOLERANCE = 0.05  # share of the grid's beats in the span the steps may differ by (at least one beat)

StartFit = Literal["on_beat", "between_beats", "outside_fits", "outside_unfit"]


@dataclass(frozen=True, kw_only=True)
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
    end_s: float | None = None

    @property
    def budget_ratio(self) -> float:
        return self.need_beats / self.grid_beats_in_span if self.grid_beats_in_span else float("inf")

    @property
    def beats_beyond_grid(self) -> int:
        return max(0, self.placed_end_beat - self.grid_length)

    @property
    def budget_fits(self) -> bool | None:
        """The steps' beats match the grid beats in [start_s, end_s) to within the tolerance (None without end_s)."""
        if self.end_s is None:
            return None
        n = self.grid_beats_in_span
        return n > 0 and abs(self.need_beats - n) <= max(1.0, BUDGET_TOLERANCE * n)

    @property
    def beats_outside_grid(self) -> float:
        """How far the start lies before the first grid beat or after the last [beats]; 0 inside."""
        before = self.nearest_beat == 0 and self.start_offset_s < 0
        after = self.nearest_beat == self.grid_length - 1 and self.start_offset_s > 0
        return abs(self.start_offset_beats) if before or after else 0.0

    @property
    def start_fit(self) -> StartFit:
        """How the start sits on the grid; the rule and the data behind it are in the module docstring."""
        if self.beats_outside_grid > OUTSIDE_GRID_BEATS:
            fits = self.budget_fits if self.end_s is not None else self.beats_beyond_grid == 0
            return "outside_fits" if fits else "outside_unfit"
        return "on_beat" if abs(self.start_offset_beats) <= ON_BEAT_BEATS else "between_beats"


def align_dance(start_s: float, end_s: float | None, need_beats: int, grid_times_s: np.ndarray) -> Alignment:
    """Snap a dance to ``grid_times_s`` (n,) [s] and measure its fit."""
    t = np.asarray(grid_times_s, dtype=float)
    if t.size < 2:
        raise ValueError(f"a grid needs at least two beats to align to, got {t.size}")
    k = nearest_beat(t, start_s)
    local = float(t[min(k + 1, t.size - 1)] - t[max(k - 1, 0)]) / (2 if 0 < k < t.size - 1 else 1)
    period = float(np.median(np.diff(t)))
    offset = float(start_s - t[k])
    if end_s is not None:
        half = period / 2
        in_span = int(((t >= start_s - half) & (t < end_s - half)).sum())
    else:
        in_span = 0
    return Alignment(
        start_s=start_s,
        nearest_beat=k,
        start_offset_s=offset,
        start_offset_beats=offset / local if local > 0 else 0.0,
        need_beats=int(need_beats),
        grid_beats_in_span=in_span,
        placed_end_beat=k + int(need_beats),
        grid_length=int(t.size),
        period_s=period,
        end_s=None if end_s is None else float(end_s),
    )
