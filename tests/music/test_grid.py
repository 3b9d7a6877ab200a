"""Beat-grid corrections: case tables and Hypothesis properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from choreo.dataset.music import grid as g
from choreo.dataset.music.grid import BeatGrid


def uniform(n=12, period=0.5, start=1.0, bpb=4, first=1) -> BeatGrid:
    t = start + period * np.arange(n)
    return BeatGrid(t, (np.arange(n) + first - 1) % bpb + 1, bpb)


grids = st.builds(
    lambda n, start, periods, bpb, first: BeatGrid(
        start + np.concatenate([[0], np.cumsum(periods[: n - 1])]), (np.arange(n) + (first % bpb)) % bpb + 1, bpb
    ),
    st.integers(3, 40),
    st.floats(0.0, 30.0),
    st.lists(st.floats(0.2, 1.5), min_size=40, max_size=40),
    st.sampled_from([2, 3, 4]),
    st.integers(0, 3),
)


@given(grids)
def test_double_then_halve_is_identity(grid):
    assert g.halve(g.double(grid)).equals(grid)


@given(grids, st.integers(-7, 7))
def test_shift_bars_round_trip(grid, k):
    assert g.shift_bars(g.shift_bars(grid, k), -k).equals(grid)
    assert np.array_equal(g.shift_bars(grid, k).times_s, grid.times_s)


@given(grids, st.data())
def test_insert_then_delete_is_identity(grid, data):
    i = data.draw(st.integers(0, len(grid) - 2))
    t = float((grid.times_s[i] + grid.times_s[i + 1]) / 2)
    ins = g.insert_beat(grid, t)
    assert len(ins) == len(grid) + 1
    assert g.delete_beat(ins, i + 1).equals(grid)


@given(grids)
def test_halve_keeps_every_other_beat(grid):
    h = g.halve(grid)
    assert np.array_equal(h.times_s, grid.times_s[::2])


def test_double_halves_the_period():
    d = g.double(uniform())
    assert len(d) == 23 and d.period_s() == pytest.approx(0.25)
    assert g.halve(d, keep=1).times_s[0] == pytest.approx(1.25)


@pytest.mark.parametrize("fraction, first", [(0.5, 1.25), (-0.5, 0.75), (0.25, 1.125)])
def test_shift_phase(fraction, first):
    s = g.shift_phase(uniform(), fraction)
    assert s.times_s[0] == pytest.approx(first) and s.period_s() == pytest.approx(0.5)


def test_two_half_phase_shifts_are_one_beat():
    u = uniform()
    twice = g.shift_phase(g.shift_phase(u, 0.5), 0.5)
    np.testing.assert_allclose(twice.times_s[:-1], u.times_s[1:])


@pytest.mark.parametrize("k, first", [(1, 4), (2, 3), (4, 1), (-1, 2)])
def test_shift_bars_moves_the_downbeat(k, first):
    assert g.shift_bars(uniform(), k).beat_in_bar[0] == first


def test_bar_index():
    assert uniform(n=9, first=3).bar_index.tolist() == [0, 0, 1, 1, 1, 1, 2, 2, 2]


@pytest.mark.parametrize(
    "op, match",
    [
        (lambda: g.shift_phase(uniform(), 1.0), "fraction of a beat"),
        (lambda: g.insert_beat(uniform(), 1.0), "already a beat"),
        (lambda: g.insert_beat(uniform(), -1.0), "before the audio"),
        (lambda: g.delete_beat(uniform(), 12), "outside the grid"),
        (lambda: g.halve(uniform(), keep=2), "keep must be"),
        (lambda: BeatGrid(np.array([1.0, 0.5]), np.array([1, 2]), 4), "must increase"),
        (lambda: g.shift_bars(BeatGrid(np.array([1.0, 2.0]), np.array([0, 0]), 4), 1), "no bar positions"),
        (lambda: g.retrack_region(uniform(), np.zeros(2000), 100, 5.0, 4.0, 80, 120), "start < end"),
        (lambda: g.retrack_region(uniform(), np.zeros(2000), 100, 1.0, 2.0, 80, 120), "too short"),
        (lambda: g.retrack_region(uniform(), np.zeros(2000), 100, 1.0, 9.0, 120, 80), "tempo range"),
    ],
)
def test_bad_operations(op, match):
    with pytest.raises(ValueError, match=match):
        op()


def test_retrack_region_replaces_only_the_region():
    # activation with peaks every 0.4 s (150 bpm) in [4, 10) s; old grid is 120 bpm everywhere
    fps = 100
    spikes = np.zeros(12 * fps)
    for t in np.arange(4.0, 10.0, 0.4):
        spikes[int(round(t * fps))] = 1.0
    act = (0.01 + 0.9 * np.convolve(spikes, np.hanning(7), mode="same")).astype(
        np.float32
    )  # activation-like: never exactly 0 or 1
    old = uniform(n=24, period=0.5, start=0.0)
    new = g.retrack_region(old, act, fps, 4.0, 10.0, 130, 170)
    np.testing.assert_allclose(new.times_s[new.times_s < 4.0], old.times_s[old.times_s < 4.0])
    inside = new.times_s[(new.times_s >= 4.0) & (new.times_s < 10.0)]
    assert np.median(np.diff(inside)) == pytest.approx(0.4, abs=0.02)
