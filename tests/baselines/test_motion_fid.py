"""FID of transitions: the Fréchet distance on known Gaussians, the motion autoencoder and its run, FID's order."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from choreo.baselines.motion.blending import BlendConfig, LinearBlend
from choreo.baselines.motion.clips import MotionError
from choreo.baselines.motion.fid import (
    MotionAEConfig,
    MotionAETrainConfig,
    frechet_distance,
    load_motion_ae,
    save_motion_ae,
    train_motion_ae,
    transition_fid,
    window_params,
    windows_array,
)
from choreo.baselines.motion.train import Recording, rotating_joints

JOINTS = ("Hips", "Spine", "Neck", "Head")
PARENTS = (-1, 0, 1, 2)  # Spine and Neck rotate; Head is an end site
TINY = MotionAEConfig(window_frames=32, hidden=8, feature_dim=4, n_down=2, kernel=3)


def whitened(n: int, dims: int, seed: int) -> np.ndarray:
    """(n, dims) with sample mean exactly 0 and unbiased covariance exactly the identity."""
    x = np.random.default_rng(seed).normal(size=(n, dims))
    q, _ = np.linalg.qr(x - x.mean(axis=0))
    return q * np.sqrt(n - 1)


def synthetic_recording(cid: str, seed: int, n_frames: int = 240) -> Recording:
    """Two joints swinging about their own axes at 0.5-2 Hz (80 fps), the root walking and turning slowly."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / 80.0
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n_frames, len(JOINTS), 1))
    for j in (1, 2):
        axis = rng.normal(size=3)
        angle = rng.uniform(0.3, 0.8) * np.sin(2 * np.pi * rng.uniform(0.5, 2.0) * t + rng.uniform(0, 2 * np.pi))
        q[:, j] = Rotation.from_rotvec(np.outer(angle, axis / np.linalg.norm(axis))).as_quat()
    yaw = rng.uniform(-np.pi, np.pi) + 0.3 * t
    q[:, 0] = Rotation.from_rotvec(np.outer(yaw, [0.0, 0.0, 1.0])).as_quat()
    speed = rng.uniform(2.0, 8.0)  # [mm/frame]
    root = np.zeros((n_frames, 3))
    root[:, 0] = np.cumsum(speed * np.cos(yaw))
    root[:, 1] = np.cumsum(speed * np.sin(yaw))
    root[:, 2] = 900.0 + 20.0 * np.sin(2 * np.pi * t)
    return Recording(cid, q, root, np.ones(n_frames, dtype=bool))


class RandomMiddle:
    """Fills the masked frames with random rotations: a transition anyone would see is broken."""

    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)

    def fill(self, quat, root_mm, start, end):
        q = quat.copy()
        q[start:end, 1:] = (
            Rotation.random((end - start) * (q.shape[1] - 1), random_state=self.rng)
            .as_quat()
            .reshape(end - start, q.shape[1] - 1, 4)
        )
        return q, root_mm.copy()


class Identity:
    def fill(self, quat, root_mm, start, end):
        return quat.copy(), root_mm.copy()


@pytest.fixture(scope="module")
def trained():
    torch.set_num_threads(1)
    recs = [synthetic_recording(f"s{k}", k) for k in range(6)]
    run = train_motion_ae(
        recs,
        JOINTS,
        PARENTS,
        80.0,
        TINY,
        MotionAETrainConfig(epochs=25, batch_size=32, lr=3e-3, stride_frames=8, n_test_files=2, seed=0),
        log=None,
    )
    return run, recs


# -- the Fréchet distance ------------------------------------------------------------------


def test_identical_sets_are_at_distance_zero():
    a = np.random.default_rng(0).normal(size=(200, 5))
    assert frechet_distance(a, a) == pytest.approx(0.0, abs=1e-8)


def test_one_dimensional_normals_have_the_closed_form():
    # N(0, 1) against N(3, 2^2): (0 - 3)^2 + (1 - 2)^2 = 10
    a = whitened(500, 1, 1)
    b = 3.0 + 2.0 * whitened(400, 1, 2)
    assert frechet_distance(a, b) == pytest.approx(10.0, rel=1e-9)
    assert frechet_distance(b, a) == pytest.approx(10.0, rel=1e-9)


def test_independent_dimensions_add_up():
    # means (0, 0) vs (1, 2), standard deviations (1, 1) vs (3, 0.5): 1 + 4 + (1 - 3)^2 + (1 - 0.5)^2 = 9.25
    a = whitened(300, 2, 3)
    b = np.array([1.0, 2.0]) + whitened(300, 2, 4) * np.array([3.0, 0.5])
    assert frechet_distance(a, b) == pytest.approx(9.25, rel=1e-9)


@pytest.mark.parametrize(
    "a, b, match",
    [
        (np.zeros((5, 3)), np.zeros((5, 2)), "same F"),
        (np.zeros(5), np.zeros(5), r"\(N, F\)"),
        (np.zeros((1, 3)), np.zeros((5, 3)), "at least 2 samples"),
        (np.full((4, 2), np.nan), np.zeros((4, 2)), "NaN"),
    ],
)
def test_bad_feature_sets_are_refused(a, b, match):
    with pytest.raises(ValueError, match=match):
        frechet_distance(a, b)


def test_fewer_samples_than_features_still_give_a_finite_distance():
    rng = np.random.default_rng(5)
    d = frechet_distance(rng.normal(size=(4, 10)), rng.normal(size=(4, 10)) + 1.0)
    assert np.isfinite(d) and d > 5.0  # the means alone are 10 apart (squared)


# -- the autoencoder -----------------------------------------------------------------------


def test_window_params_do_not_depend_on_the_heading_or_the_quaternion_sign():
    r = synthetic_recording("a", 7)
    rot = rotating_joints(PARENTS)
    q, p = r.local_quat[:32], r.root_position_mm[:32]
    turn = Rotation.from_rotvec([0.0, 0.0, 1.1])
    q2 = q.copy()
    q2[:, 0] = (turn * Rotation.from_quat(q[:, 0])).as_quat()
    q2 *= -1.0  # every quaternion negated: the same rotations
    p2 = turn.apply(p) + [500.0, -200.0, 0.0]
    a, b = window_params(q, p, rot), window_params(q2, p2, rot)
    assert a.shape == (4 * 2 + 7, 32)
    assert np.allclose(a, b, atol=1e-6)


def test_a_tiny_training_lowers_the_reconstruction_loss(trained):
    run, _ = trained
    losses = [h["train_loss"] for h in run.history]
    assert len(losses) == 25
    assert losses[-1] < losses[0]  # it starts at the PCA (the linear path), so it has less to gain than from noise
    assert run.test_files == sorted(run.test_files) and len(run.test_files) == 2
    assert not set(run.test_files) & set(run.train_files)
    assert run.test_loss is not None and np.isfinite(run.test_loss)
    # the untrained model is the training windows' PCA of as many components: training keeps it at least as good
    assert run.pca_test_loss is not None and run.test_loss < run.pca_test_loss * 1.05


def test_fid_intervals_hold_the_estimate_and_the_noise_floor_is_of_two_real_halves():
    from choreo.baselines.motion.fid import fid_interval, noise_floor

    rng = np.random.default_rng(0)
    a = rng.normal(size=(200, 3))
    fid, lo, hi = fid_interval(a, a.copy())
    assert fid == pytest.approx(0.0, abs=1e-9) and lo == pytest.approx(0.0, abs=1e-6) and hi < 1e-6
    shifted = a + [2.0, 0.0, 0.0]  # |mu_a - mu_b|^2 = 4, the covariances equal
    fid, lo, hi = fid_interval(a, shifted)
    assert fid == pytest.approx(4.0) and lo <= fid <= hi
    floor, flo, fhi = noise_floor(a)
    assert 0 < floor < 0.5 and flo <= floor <= fhi  # two halves of one distribution: near 0, not 0


def test_fid_of_real_windows_is_below_fid_of_corrupted_ones(trained):
    run, recs = trained
    test = [r for r in recs if r.c3d_id in run.test_files]
    train = [r for r in recs if r.c3d_id in run.train_files]
    real_a = run.features(windows_array(test, PARENTS, 32, 8))
    real_b = run.features(windows_array(train, PARENTS, 32, 8))
    real_vs_real = frechet_distance(real_a, real_b)
    scores = transition_fid(
        run, test, PARENTS, {"same": Identity(), "broken": RandomMiddle(0), "blend": LinearBlend(BlendConfig(8))}, 8, 8
    )
    assert scores["same"]["fid"] == pytest.approx(0.0, abs=1e-6)  # the real frames back: the same features
    assert scores["broken"]["n_windows"] == len(real_a)
    assert real_vs_real < scores["broken"]["fid"]
    assert scores["blend"]["fid"] < scores["broken"]["fid"]


def test_a_saved_autoencoder_loads_with_the_same_features(trained, tmp_path):
    run, recs = trained
    save_motion_ae(run, tmp_path / "ae")
    meta = json.loads((tmp_path / "ae" / "run.json").read_text())
    assert meta["format"] == "choreo-motion-ae/2" and meta["test_files"] == run.test_files
    back = load_motion_ae(tmp_path / "ae")
    w = windows_array(recs[:1], PARENTS, 32, 8)
    assert np.allclose(back.features(w), run.features(w), atol=1e-6)
    assert back.config == run.config and back.test_files == run.test_files


def test_a_run_of_another_kind_is_refused_by_name(tmp_path):
    (tmp_path / "run.json").write_text(json.dumps({"format": "choreo-motion-run/1"}))
    with pytest.raises(MotionError, match="not a motion autoencoder.*choreo-motion-run/1"):
        load_motion_ae(tmp_path)
    with pytest.raises(MotionError, match="no run.json"):
        load_motion_ae(tmp_path / "absent")


def test_another_skeleton_is_refused(trained):
    run, recs = trained
    with pytest.raises(MotionError, match="another skeleton layout"):
        transition_fid(run, recs, (-1, 0, 1), {"same": Identity()}, 8)
