"""Where a dance is on its track's beat grid: which grid applies, the beat nearest a time, beat times past the grid.

Every tool that places a dance on a grid asks here, so the app, the CLI, the
validator, the exchange formats and the scorer agree on

- which grid applies to a track (:func:`applicable_grid_rows`): its
  ``corrected`` grid when one is stored, else its ``detected`` one
  (:data:`GRID_PREFERENCE`); a correction never replaces the detected grid, it
  is stored beside it (see :mod:`choreo.dataset.music.pipeline`);
- the grid beat a time snaps to (:func:`nearest_beat`, :func:`nearest_beats`):
  the nearest one, the earlier of two equally near;
- where a dance sits (:func:`placement`): its stored ``grid_offset_beat`` while
  that beat is within half a period of its start, else the beat nearest its start;
- the times of beats past the grid's last beat (:func:`grid_beat_times`): the
  grid's median period carries on from its last beat, so a dance longer than
  the detected beats still has an end time.

Beat indices follow :mod:`choreo.dataset.timebase` (grid beat ``g + b`` is dance beat ``b``).
How well a placed dance fits its grid is measured in :mod:`choreo.dataset.music.align`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from choreo.dataset.music.grid import BeatGrid

GRID_PREFERENCE = ("corrected", "detected")
"""The grids a track may store, in the order they apply: a correction wins over the tracker's beats."""


def applicable_grid_rows(
    track_beats: pd.DataFrame, which: str = "auto", min_beats: int = 1
) -> tuple[str, pd.DataFrame] | None:
    """(grid name, its rows sorted by beat) of the grid that applies, from one track's rows of the ``beats`` table.

    ``which`` is ``auto`` (the first of :data:`GRID_PREFERENCE` with at least
    ``min_beats`` beats) or one grid's name; None when no grid qualifies.
    """
    order = GRID_PREFERENCE if which == "auto" else (which,)
    for g in order:
        rows = track_beats[track_beats["grid"] == g].sort_values("beat_index")
        if len(rows) >= max(1, min_beats):
            return g, rows
    return None


def grid_from_rows(rows: pd.DataFrame, default_beats_per_bar: int) -> BeatGrid:
    """The grid of stored beat rows; beats per bar from their bar positions, else ``default_beats_per_bar``.

    Raises ``ValueError`` (from :class:`BeatGrid`) when the stored times do not increase.
    """
    pos = rows["beat_in_bar"].fillna(0).to_numpy(np.int64)
    bpb = int(pos.max()) if pos.max() > 0 else default_beats_per_bar
    return BeatGrid(rows["time_s"].to_numpy(float), pos, bpb)


def nearest_beats(grid_times_s: np.ndarray, times_s: np.ndarray | float) -> np.ndarray:
    """Index of the grid beat nearest each of ``times_s`` (the earlier one on a tie), of the shape of ``times_s`` (0-d
    for one time).

    ``grid_times_s`` (n,) increasing [s]; only the two beats either side of a
    time are compared, so this is O(log n) per time.
    """
    t = np.asarray(grid_times_s, dtype=float)
    x = np.asarray(times_s, dtype=float)
    if t.size == 0:
        raise ValueError("an empty grid has no beat to snap to")
    if t.size == 1:
        return np.zeros(x.shape, dtype=np.int64)
    k = np.clip(np.searchsorted(t, x), 1, t.size - 1)
    return np.where(np.abs(t[k - 1] - x) <= np.abs(t[k] - x), k - 1, k).astype(np.int64)


def nearest_beat(grid_times_s: np.ndarray, time_s: float) -> int:
    """Index of the grid beat nearest ``time_s`` (the earlier one on a tie)."""
    return int(nearest_beats(grid_times_s, time_s))


def grid_beat_times(grid_times_s: np.ndarray, beats: np.ndarray) -> np.ndarray:
    """Times of grid beats ``beats`` [s]; a beat past the grid's last one (or a negative one, before its first) is
    extrapolated at the median period."""
    t = np.asarray(grid_times_s, dtype=float)
    if t.size < 2:
        raise ValueError(f"a grid needs at least two beats, got {t.size}")
    idx = np.asarray(beats, dtype=np.int64)
    period = float(np.median(np.diff(t)))
    after, before = idx >= t.size, idx < 0
    inside = ~(after | before)
    out = np.empty(idx.shape)
    out[inside] = t[idx[inside]]
    out[after] = t[-1] + (idx[after] - t.size + 1) * period
    out[before] = t[0] + idx[before] * period
    return out


def dance_beat_times(grid_times_s: np.ndarray, grid_offset_beat: int, n: int) -> np.ndarray:
    """(n + 1,) times of dance beats 0..n on a grid [s]; past the grid's end the median period extends it."""
    return grid_beat_times(grid_times_s, grid_offset_beat + np.arange(n + 1))


def extend_beat_times(beat_times_s: np.ndarray, n: int) -> np.ndarray:
    """(n + 1,) times of dance beats 0..n [s] from those of a shorter or longer dance, extended at its last period."""
    t = np.asarray(beat_times_s, dtype=float)
    if t.size > n:
        return t[: n + 1]
    period = float(t[-1] - t[-2]) if t.size >= 2 else 1.0
    return np.concatenate([t, t[-1] + period * np.arange(1, n + 2 - t.size)])


@dataclass(frozen=True)
class Placement:
    """Where a dance sits on the track's grid: dance beat 0 is grid beat ``offset_beat``."""

    offset_beat: int
    start_s: float
    how: str  # 'stored offset' or 'snapped to the nearest beat'


def placement(row: pd.Series, grid_times_s: np.ndarray) -> Placement:
    """The dance's offset on the grid: its stored ``grid_offset_beat`` if valid, else the beat nearest its start."""
    t = np.asarray(grid_times_s, dtype=float)
    g = row.get("grid_offset_beat")
    if (
        g is not None
        and not pd.isna(g)
        and 0 <= int(g) < t.size
        and abs(t[int(g)] - float(row["start_s"])) < 0.5 * float(np.median(np.diff(t)))
    ):
        return Placement(int(g), float(row["start_s"]), "stored offset")
    return Placement(nearest_beat(t, float(row["start_s"])), float(row["start_s"]), "snapped to the nearest beat")
