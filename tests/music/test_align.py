"""Placing a dance on a grid: the start classes of choreo.dataset.music.align, worked out by hand.

The grid is 20 beats every 0.5 s from 1.0 s (last beat at 10.5 s).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from choreo.dataset.music.align import align_dance

GRID = 1.0 + 0.5 * np.arange(20)

CASES = [
    # start_s, end_s, need, class, beats outside, fits
    (3.0, 8.0, 10, "on_beat", 0.0, True),  # beats 3.0 .. 7.5 in the span: 10
    (3.1, None, 10, "on_beat", 0.0, None),  # 0.2 beats late
    (3.2, None, 10, "between_beats", 0.0, None),  # 0.4 beats late
    (3.25, None, 10, "between_beats", 0.0, None),  # halfway: placed on the earlier beat, +0.5
    (0.8, None, 10, "between_beats", 0.4, None),  # 0.4 beats before the first beat: still its beat
    (0.0, 10.0, 18, "outside_fits", 2.0, True),  # 2 beats early; beats 1.0 .. 9.5 in the span: 18
    (0.0, 10.0, 19, "outside_fits", 2.0, True),  # one beat more is within the tolerance (max(1, 5%))
    (0.0, 10.0, 20, "outside_unfit", 2.0, False),  # two beats more is not
    (0.0, 10.0, 36, "outside_unfit", 2.0, False),  # an octave
    (0.0, None, 20, "outside_fits", 2.0, None),  # no end: placed from beat 0, the steps end with the grid
    (0.0, None, 21, "outside_unfit", 2.0, None),  # ... or one beat past it
    (12.0, 12.5, 1, "outside_unfit", 3.0, False),  # 3 beats after the last beat: no grid beat in the span
]


@pytest.mark.parametrize("start_s,end_s,need,cls,outside,fits", CASES)
def test_start_classes(start_s, end_s, need, cls, outside, fits):
    a = align_dance(start_s, end_s, need, GRID)
    assert a.start_fit == cls
    assert a.beats_outside_grid == pytest.approx(outside)
    assert a.budget_fits is fits


def test_offsets_in_beats():
    a = align_dance(3.2, None, 4, GRID)
    assert (a.nearest_beat, a.start_offset_s, a.start_offset_beats) == (4, pytest.approx(0.2), pytest.approx(0.4))
    a = align_dance(0.0, None, 4, GRID)
    assert (a.nearest_beat, a.start_offset_beats) == (0, pytest.approx(-2.0))


@given(st.floats(min_value=1.0, max_value=10.5), st.floats(min_value=0.3, max_value=0.9))
def test_a_start_inside_a_steady_grid_is_never_outside_it(start_s, period_s):
    grid = 1.0 + period_s * np.arange(int(9.5 / period_s) + 2)
    a = align_dance(start_s, None, 4, grid)
    assert a.start_fit in ("on_beat", "between_beats")
    assert abs(a.start_offset_beats) <= 0.5 + 1e-9


def _restart(ds, start_s: float, end_s: float) -> None:
    with ds.transaction("test: move the waltz's start") as txn:
        ch = txn.read("choreographies")
        w = ch["choreography_id"] == "DEMO_W_1"
        txn.write("choreographies", ch.assign(start_s=ch["start_s"].mask(w, start_s), end_s=ch["end_s"].mask(w, end_s)))


@pytest.mark.parametrize(
    "start_s,end_s,code,severity,strict_exit",
    [
        (0.5, 28.5, None, None, 0),  # the demo: on its first beat (0.5 s), 42 beats to 28.5 s
        (0.0, 28.5, "align.start_offset", "info", 0),  # the file's start, 0.75 beats early, the 42 beats fit from 0.5 s
        (0.75, 28.75, "align.start_offset", "info", 0),  # 0.375 beats late
        (0.0, 14.0, "align.start_off_grid", "warning", 1),  # 0.75 beats early and only 21 grid beats for 42
    ],
)
def test_validator_on_the_demo_waltz(demo, start_s, end_s, code, severity, strict_exit):
    """Demo waltz grid: 60 beats every 2/3 s from 0.5 s; DEMO_W_1 has 42 beats of steps."""
    from choreo.dataset.validate import validate

    _restart(demo, start_s, end_s)
    rep = validate(demo, check_files=False)
    found = [(f.code, f.severity) for f in rep.findings if f.code.startswith("align.start")]
    assert found == ([(code, severity)] if code else [])
    assert rep.exit_code(strict=True) == strict_exit
