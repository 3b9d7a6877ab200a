"""The 3D animation's camera: the whole path for a dancer who stays put, a followed window for one who travels."""

from __future__ import annotations

import numpy as np
import pytest

from choreo.dataset.mocap.plot import animation_figure


def _walker(n_frames: int = 400, fps: float = 80.0, travel_mm: float = 8000.0) -> np.ndarray:
    """Three points of a 1.8 m body walking along x at a constant speed, swaying 100 mm sideways at 1 Hz."""
    t = np.arange(n_frames) / fps
    x = travel_mm * t / t[-1]
    y = 100.0 * np.sin(2 * np.pi * t)
    body = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1000.0], [0.0, 0.0, 1800.0]])
    return body[None, :, :] + np.stack([x, y, np.zeros_like(x)], axis=1)[:, None, :]


def test_without_follow_the_scene_holds_the_whole_path():
    fig = animation_figure(_walker(), ["foot", "hip", "head"], 80.0, max_frames=50)
    lo, hi = fig.layout.scene.xaxis.range
    assert lo < 0 and hi > 8000
    assert all(f.layout.scene.xaxis.range is None for f in fig.frames)  # one scene for every frame


def test_a_followed_dancer_stays_in_the_middle_of_a_fixed_window():
    pts = _walker()
    fig = animation_figure(pts, ["foot", "hip", "head"], 80.0, max_frames=50, follow_mm=3000.0)
    assert list(fig.layout.scene.xaxis.range) == list(fig.frames[0].layout.scene.xaxis.range)
    for f in fig.frames:
        k = int(f.name)
        (x0, x1), (y0, y1) = f.layout.scene.xaxis.range, f.layout.scene.yaxis.range
        assert x1 - x0 == pytest.approx(3000.0) and y1 - y0 == pytest.approx(3000.0)
        # the body inside its frame's window, near the middle (the smoothing lags a walk by a few cm)
        assert x0 < pts[k, :, 0].min() and pts[k, :, 0].max() < x1
        assert abs((x0 + x1) / 2 - pts[k, 0, 0]) < 150.0
        assert abs((y0 + y1) / 2) < 100.0  # the sway is smoothed away: the floor does not shake with each step
    assert fig.frames[-1].layout.scene.xaxis.range[0] > 5000  # the window went along


@pytest.mark.slow
def test_the_preview_follows_only_a_dance_that_crosses_the_room():
    from choreo.annotator.views.preview import FOLLOW_WINDOW_MM, _preview_figure

    bones = [(0, 1), (1, 2)]
    moving = _preview_figure(_walker(), ("foot", "hip", "head"), bones, 80.0, "walk")
    staying = _preview_figure(_walker(travel_mm=1000.0), ("foot", "hip", "head"), bones, 80.0, "step")
    x0, x1 = moving.layout.scene.xaxis.range
    assert x1 - x0 == pytest.approx(FOLLOW_WINDOW_MM) and moving.frames[-1].layout.scene.xaxis.range[0] > 5000
    assert staying.frames[-1].layout.scene.xaxis.range is None


def test_a_window_must_have_a_width():
    with pytest.raises(ValueError, match="wider than 0 mm"):
        animation_figure(_walker(), ["a", "b", "c"], 80.0, follow_mm=0.0)
