"""The study's videos: the stick figure fitted and centred on a floor, one camera for every dance of a song."""

from __future__ import annotations

import numpy as np
import pytest

from choreo.baselines.cau.data import current_dances
from choreo.baselines.motion.clips import load_clip_library
from choreo.baselines.motion.sequence import assemble, resample, step_timings
from choreo.baselines.motion.video import VideoConfig, camera_for, follow_centre, render_frames
from choreo.dataset.music.pipeline import load_grid


@pytest.fixture(scope="module")
def waltz(demo_template):
    from choreo.dataset.store import Dataset

    ds = Dataset.open(demo_template)
    d = next(d for d in current_dances(ds, {"demo-waltz"}) if d.track_id == "demo-waltz")
    lib = load_clip_library(ds)
    grid = load_grid(ds, "demo-waltz")[1].times_s
    full = resample(assemble(step_timings(list(zip(d.caus, d.n_beats)), grid, d.start_beat), lib), 10)
    half = resample(assemble(step_timings(list(zip(d.caus[:3], d.n_beats[:3])), grid, d.start_beat), lib), 10)
    return full, half


def figure_pixels(frame: np.ndarray, cfg: VideoConfig) -> np.ndarray:
    """(n, 2) rows and columns of the pixels in the figure's colours."""
    colours = np.array([cfg.trunk_colour, cfg.left_colour, cfg.right_colour])
    near = (np.abs(frame[:, :, None, :].astype(int) - colours[None, None]) < 30).all(axis=-1).any(axis=-1)
    near[:24] = False  # the time and the letter at the top
    return np.argwhere(near)


def test_the_figure_is_fitted_and_centred(waltz):
    full, _ = waltz
    cfg = VideoConfig(show_steps=False)
    frames = list(render_frames(full, [], cfg))
    assert frames[0].shape == (480, 640, 3)
    for k in (len(frames) // 4, len(frames) // 2, 3 * len(frames) // 4):
        px = figure_pixels(frames[k], cfg)
        rows, cols = px[:, 0], px[:, 1]
        assert rows.max() - rows.min() > 0.6 * 480  # fitted: the figure fills most of the height (it was ~90 px)
        assert abs((cols.min() + cols.max()) / 2 - 320) < 0.15 * 640  # centred: the camera follows the dancer
        assert rows.min() >= 0.05 * 480 and rows.max() <= 0.97 * 480  # inside the frame with a margin
    floor = (np.abs(frames[len(frames) // 2].astype(int) - cfg.floor_colour) < 6).all(axis=-1)
    assert floor.sum() > 2000  # the floor grid is drawn


def test_one_camera_for_the_dances_of_a_song(waltz):
    full, half = waltz
    both = camera_for([full, half])
    assert both.scale_px_per_mm <= min(camera_for([full]).scale_px_per_mm, camera_for([half]).scale_px_per_mm) + 1e-12
    a = next(render_frames(full, [], VideoConfig(), both))
    b = next(render_frames(half, [], VideoConfig(), both))
    assert a.shape == b.shape


def test_the_camera_centre_is_smoothed_and_held_at_the_ends():
    root = np.zeros((21, 3))
    root[10:, 0] = 1000.0  # a jump of 1 m at frame 10
    c = follow_centre(root, fps=10.0, follow_s=1.0)  # a moving average over 11 frames
    assert c[0, 0] == 0.0 and c[-1, 0] == pytest.approx(1000.0) and (c[:, 2] == 0).all()
    assert c[10, 0] == pytest.approx(1000.0 * 6 / 11)
    assert (np.diff(c[:, 0]) >= 0).all()
