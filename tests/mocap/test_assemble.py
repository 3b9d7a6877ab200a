"""The assembled dance: clips fitted to their beats, continuous on the floor, blended at junctions, holds for waits."""

from __future__ import annotations

import numpy as np
import pytest

from choreo.dataset.mocap.assemble import Segment, assemble


def walk(n: int, x0: float, dx: float) -> np.ndarray:
    p = np.zeros((n, 2, 3))
    p[:, 0, 0] = x0 + dx * np.arange(n)
    p[:, 1, 0] = p[:, 0, 0]
    p[:, 1, 2] = 1000.0
    return p


def test_segments_fit_their_beats_and_join_on_the_floor():
    segs = [
        Segment(walk(80, 0.0, 10.0), 80.0, 2.0, "A"),
        Segment(None, 80.0, 0.5, "NIL"),
        Segment(walk(40, 5000.0, 10.0), 80.0, 1.0, "B"),
    ]
    a = assemble(segs, fps=20.0, blend_s=0.0)
    assert a.points.shape == (40 + 10 + 20, 2, 3)
    assert list(np.bincount(a.step_of_frame)) == [40, 10, 20]
    end_a = a.points[39, 0]
    assert np.allclose(a.points[40:50, 0], end_a)  # the wait holds the last pose
    assert np.allclose(a.points[50, 0, :2], end_a[:2])  # B starts where A ended, not 5 m away
    assert np.all(np.diff(a.points[:, 0, 0]) >= -1e-9)


def test_blend_is_linear_from_the_last_pose():
    segs = [Segment(walk(10, 0.0, 0.0), 10.0, 1.0, "A"), Segment(walk(10, 0.0, 0.0) + [0, 0, 100.0], 10.0, 1.0, "B")]
    a = assemble(segs, fps=10.0, blend_s=0.3)
    z = a.points[10:14, 0, 2]
    assert np.allclose(z, [25.0, 50.0, 75.0, 100.0])


def test_nothing_to_show():
    with pytest.raises(ValueError, match="no step of this dance has motion"):
        assemble([Segment(None, 80.0, 1.0, "NIL")])
