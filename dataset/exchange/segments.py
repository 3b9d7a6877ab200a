"""Timed segments: the common form of beat grids and dances in other tools' files.

A :class:`Segment` is a labelled span ``[start_s, end_s)`` in seconds from the start of the audio
(see :mod:`choreo.dataset.timebase`); a beat is an instant, ``end_s == start_s``. A dance becomes one
segment per step, from the time of its first dance beat on the grid to the time of the beat
after its last. Read back, a segment's start and end snap to the nearest dance beats, so a
boundary moved by less than half a beat is the same step; uncovered beats become NIL waits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from choreo.dataset.choreography import StepSpec
from choreo.dataset.music.grid import BeatGrid
from choreo.dataset.music.placement import dance_beat_times, nearest_beat
from choreo.dataset.store import DatasetError


@dataclass(frozen=True)
class Segment:
    start_s: float  # [s]
    end_s: float  # [s]; equal to start_s for an instant (a beat)
    label: str


def beat_segments(grid: BeatGrid) -> list[Segment]:
    """One instant per beat, labelled with its position in the bar ('1' = downbeat), or '' when bars are unknown."""
    labels = [str(int(b)) if grid.has_bars else "" for b in grid.beat_in_bar]
    return [Segment(float(t), float(t), lab) for t, lab in zip(grid.times_s, labels)]


def grid_from_instants(segments: Sequence[Segment], beats_per_bar: int, source: str) -> BeatGrid:
    """A beat grid from instants (their starts; labels give bar positions).

    The first beat whose label is a number from 1 to ``beats_per_bar`` fixes the bar phase and
    the others count on from it, so an annotator who inserts or deletes beats need not renumber
    them; without any such label the bars are unknown.
    """
    times = np.array(sorted(s.start_s for s in segments), dtype=float)
    if times.size < 2:
        raise DatasetError(f"{source}: {times.size} beat(s); a beat grid needs at least two")
    if not np.all(np.isfinite(times)) or times[0] < 0:
        raise DatasetError(f"{source}: beat times must be finite and not negative (first {times[0]!r})")
    dup = np.flatnonzero(np.diff(times) <= 0)
    if dup.size:
        raise DatasetError(f"{source}: two beats at {times[dup[0]]:.6f} s; remove one")
    ordered = sorted(segments, key=lambda s: s.start_s)
    phase = next(
        (
            (i, int(s.label))
            for i, s in enumerate(ordered)
            if s.label.strip().isdigit() and 1 <= int(s.label) <= beats_per_bar
        ),
        None,
    )
    if phase is None:
        pos = np.zeros(times.size, dtype=np.int64)
    else:
        k, first = phase
        pos = ((np.arange(times.size) - k + first - 1) % beats_per_bar + 1).astype(np.int64)
    return BeatGrid(times, pos, beats_per_bar)


def dance_segments(specs: Sequence[StepSpec], grid_times_s: np.ndarray, offset_beat: int) -> list[Segment]:
    """One segment per step of a dance placed at grid beat ``offset_beat`` (past the grid's end the median period
    extends it)."""
    n = sum(s.n_beats for s in specs)
    t = dance_beat_times(grid_times_s, offset_beat, n)
    out, b = [], 0
    for s in specs:
        out.append(Segment(float(t[b]), float(t[b + s.n_beats]), s.cau))
        b += s.n_beats
    return out


def specs_from_segments(
    segments: Sequence[Segment], grid_times_s: np.ndarray, offset_beat: int, source: str
) -> list[StepSpec]:
    """The steps the segments describe on a dance that starts at grid beat ``offset_beat``.

    Raises DatasetError naming the segment when one lasts under half a beat, overlaps the one
    before it by a beat or more, or starts before the dance's first beat.
    """
    segs = sorted((s for s in segments if s.label.strip()), key=lambda s: s.start_s)
    if not segs:
        raise DatasetError(f"{source}: no labelled segments; a dance needs at least one step")
    t = np.asarray(grid_times_s, dtype=float)
    period = float(np.median(np.diff(t)))
    last = max(s.end_s for s in segs)
    n = max(1, len(t) - offset_beat) + max(0, int(np.ceil((last - t[-1]) / period)) + 2)
    beats = dance_beat_times(t, offset_beat, n)  # times of dance beats 0..n

    specs: list[StepSpec] = []
    cursor = 0
    for i, s in enumerate(segs):
        where = f"{source}: segment {i + 1} ({s.label!r} at {s.start_s:.3f}-{s.end_s:.3f} s)"
        if s.start_s < beats[0] - period / 2:
            raise DatasetError(f"{where} starts before the dance's first beat at {beats[0]:.3f} s")
        b0, b1 = nearest_beat(beats, s.start_s), nearest_beat(beats, s.end_s)
        if b1 <= b0:
            raise DatasetError(
                f"{where} lasts less than half a beat (the beat is {period:.3f} s); make it span its beats"
            )
        if b0 < cursor:
            raise DatasetError(
                f"{where} overlaps the step before it, which ends at dance beat {cursor} ({beats[cursor]:.3f} s)"
            )
        specs += [StepSpec("NIL", 1)] * (b0 - cursor)  # uncovered beats are waits
        label = s.label.strip()
        specs += [StepSpec("NIL", 1)] * (b1 - b0) if label == "NIL" else [StepSpec(label, b1 - b0)]
        cursor = b1
    return specs
