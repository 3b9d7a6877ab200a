"""Music2Quater: motion variance on known rotations, a tiny training, the generated shapes, the saved run."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from choreo.baselines.cau.data import N_CHANNELS
from choreo.baselines.motion.clips import MotionError
from choreo.baselines.motion.music2quater import (
    DanceExample,
    Music2QuaterConfig,
    Music2QuaterTrainConfig,
    load_music2quater,
    motion_variance,
    music_at_frames,
    save_music2quater,
    train_music2quater,
    variance_over_time,
)
from choreo.baselines.motion.train import frame_params, rotating_joints

JOINTS = ("Hips", "Spine", "Neck", "Head")
PARENTS = (-1, 0, 1, 2)  # Spine and Neck rotate; Head is an end site
TINY = Music2QuaterConfig(hidden=16, code_dim=8, layers=1)


def z_quat(angles_rad) -> np.ndarray:
    return Rotation.from_rotvec(np.outer(np.atleast_1d(angles_rad), [0.0, 0.0, 1.0])).as_quat()


def example(name: str, track: str, seed: int, n: int = 120) -> DanceExample:
    """The spine turns with the first music channel, the neck with the second: a mapping a GRU can learn."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 25.0
    music = np.zeros((N_CHANNELS, n), np.float32)
    music[0] = np.sin(2 * np.pi * rng.uniform(0.5, 1.5) * t)
    music[1] = np.cos(2 * np.pi * rng.uniform(0.5, 1.5) * t)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, len(JOINTS), 1))
    q[:, 1] = z_quat(0.6 * music[0])
    q[:, 2] = Rotation.from_rotvec(np.outer(0.6 * music[1], [1.0, 0.0, 0.0])).as_quat()
    root = np.zeros((n, 3))
    root[:, 2] = 900.0
    j, r = frame_params(q, root, rotating_joints(PARENTS))
    return DanceExample(name=name, track_id=track, music=music, joints=j, root=r)


@pytest.fixture(scope="module")
def trained():
    torch.set_num_threads(1)
    ex = [example(f"D{k}", f"T-{k % 3}", k) for k in range(6)]
    tcfg = Music2QuaterTrainConfig(epochs=15, batch_size=4, crop_frames=60, lr=1e-2, n_test_tracks=1, max_train_s=60)
    return train_music2quater(ex, JOINTS, PARENTS, TINY, tcfg), ex


# -- motion variance -------------------------------------------------------------------------


def test_variance_of_known_rotations():
    q = np.tile([0.0, 0.0, 0.0, 1.0], (40, 3, 1))
    q[:, 1] = z_quat(np.tile([0.2, -0.2], 20))  # +-0.2 rad about z: the mean is the identity, 0.2^2 from it
    q[:, 2] = z_quat(np.full(40, 1.0))  # turned but still
    assert motion_variance(q, [1, 2]) == pytest.approx([0.04, 0.0], abs=1e-9)


def test_a_pose_that_stops_scores_zero_after_it_stops():
    q = np.tile([0.0, 0.0, 0.0, 1.0], (25 * 12, 2, 1))
    q[:125, 1] = z_quat(np.tile([0.3, -0.3], 62 + 1)[:125])  # moves for the first 5 s at 25 fps, then holds
    q[125:, 1] = q[124, 1]
    seg = variance_over_time(q, [1], 25.0, 5.0)
    assert len(seg) == 3  # 5 s, 5 s, 2 s
    assert seg[0] == pytest.approx(0.09, rel=1e-3) and np.allclose(seg[1:], 0.0, atol=1e-12)


def test_bad_rotations_are_refused():
    with pytest.raises(ValueError, match=r"\(n_frames, n_joints, 4\)"):
        motion_variance(np.zeros((5, 3)), [0])


def test_music_is_read_at_the_motion_frames():
    f = np.vstack([np.arange(10.0)] * N_CHANNELS)  # channel value = feature frame index (25 fps)
    m = music_at_frames(f, start_s=0.2, n_frames=4, fps=50.0)  # times 0.2, 0.22, 0.24, 0.26 s = frames 5, 5.5, 6, 6.5
    assert np.allclose(m[0], [5.0, 5.5, 6.0, 6.5]) and m.shape == (N_CHANNELS, 4)


# -- the model -------------------------------------------------------------------------------


def test_a_tiny_training_lowers_the_loss(trained):
    run, _ = trained
    losses = [h["train_loss"] for h in run.history]
    assert len(losses) >= 5
    assert losses[-1] < 0.7 * losses[0]
    assert len(run.test_tracks) == 1 and run.test_tracks[0] not in run.train_tracks


def test_generated_motion_has_unit_quaternions_and_the_skeleton_shape(trained):
    run, ex = trained
    quat, root = run.generate(ex[0].music[:, :37])
    assert quat.shape == (37, len(JOINTS), 4) and root.shape == (37, 3)
    assert np.allclose(np.linalg.norm(quat, axis=-1), 1.0, atol=1e-6)
    assert np.allclose(quat[:, 3], [0.0, 0.0, 0.0, 1.0])  # the end site does not rotate
    assert np.isfinite(root).all()
    with pytest.raises(ValueError, match=f"music must be \\({N_CHANNELS}, n_frames\\)"):
        run.generate(np.zeros((3, 10)))


def test_a_saved_run_generates_the_same_motion(trained, tmp_path):
    run, ex = trained
    save_music2quater(run, tmp_path / "m2q")
    assert json.loads((tmp_path / "m2q" / "run.json").read_text())["format"] == "choreo-music2quater/1"
    back = load_music2quater(tmp_path / "m2q")
    assert np.allclose(back.generate(ex[1].music)[0], run.generate(ex[1].music)[0], atol=1e-6)
    (tmp_path / "other" / "run.json").parent.mkdir()
    (tmp_path / "other" / "run.json").write_text(json.dumps({"format": "choreo-motion-run/1"}))
    with pytest.raises(MotionError, match="not a Music2Quater run"):
        load_music2quater(tmp_path / "other")


def test_holding_out_every_track_is_refused():
    ex = [example("D0", "T-0", 0), example("D1", "T-1", 1)]
    with pytest.raises(MotionError, match="2 tracks cannot hold out 2"):
        train_music2quater(ex, JOINTS, PARENTS, TINY, Music2QuaterTrainConfig(n_test_tracks=2))
