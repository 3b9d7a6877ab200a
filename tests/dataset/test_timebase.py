import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from choreo.dataset.timebase import (
    Span,
    beat_budget,
    implied_tempo_bpm,
    music_frame_to_s,
    s_to_music_frame,
    step_at_beat,
    step_start_beats,
)


@pytest.mark.parametrize(
    "beats, starts",
    [([], []), ([12], [0]), ([12, 3, 3], [0, 12, 15]), ([1, 1, 1, 4], [0, 1, 2, 3])],
)
def test_step_start_beats(beats, starts):
    assert step_start_beats(beats).tolist() == starts


@pytest.mark.parametrize("beats", [[0], [3, -1], [2, 0, 2]])
def test_step_start_beats_rejects_empty_steps(beats):
    with pytest.raises(ValueError, match="at least 1 beat"):
        step_start_beats(beats)


@given(st.lists(st.integers(1, 64), min_size=1, max_size=200))
def test_steps_are_contiguous_and_cover_the_budget(beats):
    starts = step_start_beats(beats)
    ends = starts + np.asarray(beats)
    assert starts[0] == 0
    assert (starts[1:] == ends[:-1]).all()  # half-open spans touch, never overlap or gap
    assert ends[-1] == beat_budget(beats)


@given(st.lists(st.integers(1, 16), min_size=1, max_size=50), st.data())
def test_every_beat_belongs_to_exactly_one_step(beats, data):
    starts = step_start_beats(beats)
    b = data.draw(st.integers(-3, beat_budget(beats) + 3))
    k = step_at_beat(starts, beats, b)
    if 0 <= b < beat_budget(beats):
        assert k is not None and starts[k] <= b < starts[k] + beats[k]
    else:
        assert k is None


@given(st.integers(0, 10_000_000))
def test_music_frames_round_trip_through_seconds(frame):
    assert s_to_music_frame(music_frame_to_s(frame)) == frame


@given(st.floats(0, 1e6), st.floats(1e-3, 1e3))
def test_span_half_open(start, length):
    end = start + length
    if not end > start:
        return
    s = Span(start, end)
    assert s.contains(start) and not s.contains(end)
    assert not s.overlaps(Span(end, end + 1.0)) and s.touches(Span(end, end + 1.0))


@pytest.mark.parametrize("start, end", [(1.0, 1.0), (2.0, 1.0), (float("nan"), 1.0)])
def test_span_rejects_empty_and_reversed(start, end):
    with pytest.raises(ValueError, match="span"):
        Span(start, end)


def test_implied_tempo():
    assert implied_tempo_bpm(84, 57.56) == pytest.approx(87.56, abs=0.01)
    with pytest.raises(ValueError, match="positive"):
        implied_tempo_bpm(4, 0)
