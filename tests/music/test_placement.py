"""Where a dance is on its grid (choreo.dataset.music.placement): which grid applies, snapping, beats past the grid's
end.

Worked out by hand on a grid of beats every 0.5 s from 1.0 s, and against
brute force (the argmin of the distance) for snapping.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from choreo.dataset.music.placement import (
    applicable_grid_rows,
    dance_beat_times,
    extend_beat_times,
    grid_beat_times,
    grid_from_rows,
    nearest_beat,
    nearest_beats,
    placement,
)
from choreo.dataset.timebase import beat_period_s, beat_times_tempo_bpm

GRID = 1.0 + 0.5 * np.arange(8)  # last beat at 4.5 s


def beats_rows(**grids: int) -> pd.DataFrame:
    """Rows of the beats table for one track: ``grid name -> number of beats`` (0.5 s apart, bars of 3)."""
    rows = [
        {"track_id": "T", "grid": g, "beat_index": i, "time_s": 1.0 + 0.5 * i, "beat_in_bar": i % 3 + 1}
        for g, n in grids.items()
        for i in range(n)
    ]
    return pd.DataFrame(rows, columns=["track_id", "grid", "beat_index", "time_s", "beat_in_bar"])


def test_a_corrected_grid_applies_before_the_detected_one():
    which, rows = applicable_grid_rows(beats_rows(detected=6, corrected=4))
    assert which == "corrected" and rows["beat_index"].tolist() == [0, 1, 2, 3]
    assert applicable_grid_rows(beats_rows(detected=6))[0] == "detected"
    assert applicable_grid_rows(beats_rows(detected=6, corrected=4), "detected")[0] == "detected"
    assert applicable_grid_rows(beats_rows(detected=6), "corrected") is None
    assert applicable_grid_rows(beats_rows()) is None


def test_a_grid_under_the_minimum_beats_does_not_apply():
    assert applicable_grid_rows(beats_rows(detected=5, corrected=1))[0] == "corrected"
    assert applicable_grid_rows(beats_rows(detected=5, corrected=1), min_beats=2)[0] == "detected"
    assert applicable_grid_rows(beats_rows(detected=1), min_beats=2) is None


def test_rows_become_a_grid_with_their_bars_or_the_default():
    rows = applicable_grid_rows(beats_rows(detected=6))[1]
    g = grid_from_rows(rows, 4)
    assert g.beats_per_bar == 3 and np.allclose(g.times_s, 1.0 + 0.5 * np.arange(6))
    assert grid_from_rows(rows.assign(beat_in_bar=np.nan), 4).beats_per_bar == 4
    with pytest.raises(ValueError, match="increase"):
        grid_from_rows(rows.assign(time_s=1.0), 4)


@pytest.mark.parametrize(
    "time_s, beat", [(1.0, 0), (1.24, 0), (1.25, 0), (1.26, 1), (0.0, 0), (4.5, 7), (9.0, 7), (2.9, 4)]
)
def test_a_time_snaps_to_the_nearest_beat_the_earlier_on_a_tie(time_s, beat):
    assert nearest_beat(GRID, time_s) == beat


@given(st.lists(st.integers(0, 100_000), min_size=1, max_size=12, unique=True), st.floats(-10, 110, allow_nan=False))
def test_snapping_is_the_argmin_of_the_distance(times_ms, time_s):
    t = np.sort(np.asarray(times_ms)) / 1000.0  # beats at least a millisecond apart, as tracked beats are
    assert nearest_beat(t, time_s) == int(np.argmin(np.abs(t - time_s)))
    many = np.array([time_s, time_s + 0.3, time_s - 7.0])
    assert nearest_beats(t, many).tolist() == [int(np.argmin(np.abs(t - x))) for x in many]


def test_an_empty_grid_has_no_beat_to_snap_to():
    with pytest.raises(ValueError, match="empty grid"):
        nearest_beat(np.zeros(0), 1.0)


def test_beats_past_the_grid_are_extrapolated_at_the_median_period():
    t = np.array([0.0, 0.5, 1.0, 1.6])  # periods 0.5, 0.5, 0.6: median 0.5
    assert np.allclose(grid_beat_times(t, np.array([1, 3, 4, 6])), [0.5, 1.6, 2.1, 3.1])
    assert np.allclose(dance_beat_times(t, 2, 3), [1.0, 1.6, 2.1, 2.6])
    with pytest.raises(ValueError, match="two beats"):
        grid_beat_times(t[:1], np.array([0]))


def test_a_dance_s_beat_times_extend_at_their_last_period():
    t = np.array([1.0, 1.5, 2.1])
    assert np.allclose(extend_beat_times(t, 4), [1.0, 1.5, 2.1, 2.7, 3.3])
    assert np.allclose(extend_beat_times(t, 1), [1.0, 1.5])


def test_a_stored_offset_holds_while_it_is_near_the_start():
    row = pd.Series({"start_s": 2.05, "grid_offset_beat": 2})
    assert placement(row, GRID).offset_beat == 2 and placement(row, GRID).how == "stored offset"
    moved = pd.Series({"start_s": 3.0, "grid_offset_beat": 2})  # beat 2 is at 2.0 s, two periods away
    assert placement(moved, GRID).offset_beat == 4 and placement(moved, GRID).how == "snapped to the nearest beat"
    none = pd.Series({"start_s": 1.7, "grid_offset_beat": None})
    assert placement(none, GRID).offset_beat == 1


def test_tempo_of_beat_times_and_period_of_a_tempo():
    assert beat_times_tempo_bpm([0.0, 0.5, 1.0, 1.6]) == pytest.approx(120.0)  # median period 0.5 s
    assert beat_period_s(90.0) == pytest.approx(2 / 3)
    with pytest.raises(ValueError):
        beat_times_tempo_bpm([1.0])
    with pytest.raises(ValueError):
        beat_period_s(0.0)
