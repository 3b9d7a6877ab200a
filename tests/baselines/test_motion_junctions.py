"""Real junctions from the clip table, the in-betweening metrics on hand-computed cases, the transition baselines,
the cut choice, resuming a training, and BVH rotation orders away from gimbal lock."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch
from scipy.spatial.transform import Rotation

from choreo.baselines.motion.clips import MotionError
from choreo.baselines.motion.cuts import choose_shift, cut_cost
from choreo.baselines.motion.export import choose_euler_order, continuous_euler, euler_report
from choreo.baselines.motion.inpainting import InpaintConfig
from choreo.baselines.motion.junctions import dance_types, junction_heldout, junctions_from_clips
from choreo.baselines.motion.metrics import end_jumps_mm_s, foot_skating_mm_s, global_quat, l2p, l2q, npss
from choreo.baselines.motion.rotations import geodesic_rad
from choreo.baselines.motion.train import InpaintTrainConfig, TrainState, Windows, train_windows
from choreo.baselines.motion.transitions import CrossFade, ZeroVelocity, baseline

# -- the junction set ------------------------------------------------------------------------------------------


def clips_table(rows) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=["clip_id", "cau", "c3d_id", "start_frame", "end_frame"])


TABLE = clips_table(
    [
        # recording 14: three clips end to end (the release's 1.2-frame gaps), then one long after
        ("T-2-1@14", "T-2-1", "14", 101.2, 200.0),
        ("T-1-1@14", "T-1-1", "14", 0.0, 100.0),  # listed out of order: the table is sorted by frame
        ("T-3-1@14", "T-3-1", "14", 201.2, 300.0),
        ("T-4-1@14", "T-4-1", "14", 600.0, 700.0),  # 300 frames after the last: not one movement
        # recording ll: two clips overlapping by 2 frames, then a 52-frame gap
        ("R-1-1@ll", "R-1-1", "ll", 0.0, 480.0),
        ("R-2-1@ll", "R-2-1", "ll", 478.0, 960.0),
        ("R-3-1@ll", "R-3-1", "ll", 1012.0, 1200.0),
        # a recording with a single clip has none
        ("C-1-1@x", "C-1-1", "x", 10.0, 200.0),
    ]
)


def test_junctions_are_the_consecutive_clips_of_one_recording():
    js = junctions_from_clips(TABLE)
    assert [(j.c3d_id, j.before_clip_id, j.after_clip_id) for j in js] == [
        ("14", "T-1-1@14", "T-2-1@14"),
        ("14", "T-2-1@14", "T-3-1@14"),
        ("ll", "R-1-1@ll", "R-2-1@ll"),
    ]
    first = js[0]
    # half-way through the gap 100 .. 101.2 is 100.6: the clip after starts at frame 101
    assert (first.boundary_frame, first.before_start_frame, first.after_end_frame) == (101, 0, 200)
    assert first.gap_frames == pytest.approx(1.2)
    assert (js[2].boundary_frame, js[2].gap_frames) == (479, -2.0)
    assert [j.before_cau for j in js] == ["T-1-1", "T-2-1", "R-1-1"]
    # a looser gap joins the 52-frame one too, never the 300-frame one
    assert len(junctions_from_clips(TABLE, max_gap_frames=60)) == 4


def test_a_clips_table_without_its_columns_is_refused():
    with pytest.raises(ValueError, match="missing \\['end_frame'\\]"):
        junctions_from_clips(TABLE.drop(columns=["end_frame"]))


@pytest.mark.parametrize(
    ("n", "shift", "fits"),
    [
        (16, 0, True),  # [93, 109) inside [0, 200)
        (64, 0, True),
        (16, 7, True),  # [100, 116): one frame of the clip before still in the span
        (16, 8, False),  # [101, 117): the span no longer covers the cut
        (16, -7, True),
        (16, -8, False),  # [85, 101): ends at the boundary, nothing of the clip after
        (200, 0, False),  # longer than the clips allow
    ],
)
def test_a_span_fits_when_it_covers_the_cut_inside_both_clips(n, shift, fits):
    j = junctions_from_clips(TABLE)[0]
    assert j.span_fits(n, shift) is fits


def test_held_out_recordings_hold_junctions_one_per_dance_type():
    clips = pd.concat(
        [
            TABLE,
            clips_table([("C-2-1@qq", "C-2-1", "qq", 0.0, 100.0), ("C-3-1@qq", "C-3-1", "qq", 100.0, 200.0)]),
        ]
    )
    js = junctions_from_clips(clips)
    types = dance_types(clips)
    assert types == {"14": "T", "ll": "R", "x": "C", "qq": "C"}
    ids = ["14", "ll", "x", "qq", "y", "z"]
    for seed in range(5):
        train, test = junction_heldout(ids, js, 2, seed, types)
        assert len(test) == 2 and set(test) <= {"14", "ll", "qq"} and len({types[t] for t in test}) == 2
        assert sorted(train + test) == sorted(ids)
    with pytest.raises(MotionError, match="3 of 6 recordings hold real junctions"):
        junction_heldout(ids, js, 4, 0, types)


# -- metrics against hand-computed cases ------------------------------------------------------------------------


def test_l2q_is_the_quaternion_distance_over_joints_with_the_nearer_sign():
    t = np.tile([0.0, 0.0, 0.0, 1.0], (2, 2, 1))
    p = t.copy()
    p[0, 1] = Rotation.from_rotvec([0.0, 0.0, np.pi / 2]).as_quat()  # (0, 0, sin 45, cos 45)
    p[1] = -p[1]  # the same rotations with the other sign: no distance
    # frame 0: |(0, 0, .7071, .7071 - 1)| = sqrt(2 - 2 cos 45) = 0.7654; frame 1: 0
    assert l2q(p, t) == pytest.approx(np.sqrt(2 - 2 * np.cos(np.pi / 4)) / 2)


def test_global_quat_composes_parents_first():
    parents = (-1, 0, 1)
    local = np.tile(Rotation.from_rotvec([0.0, 0.0, 0.3]).as_quat(), (1, 3, 1))
    g = global_quat(parents, local)
    assert geodesic_rad(g[0, 2], Rotation.from_rotvec([0.0, 0.0, 0.9]).as_quat()) == pytest.approx(0.0, abs=1e-12)


def test_l2p_is_root_relative_in_metres():
    t = np.zeros((2, 2, 3))
    t[:, 1] = [0.0, 0.0, 1000.0]
    p = t + [500.0, 0.0, 0.0]  # the whole body moved: no root-relative error
    assert l2p(p, t) == pytest.approx(0.0)
    p[0, 1] += [300.0, 400.0, 0.0]  # one joint off by 500 mm in frame 0
    assert l2p(p, t) == pytest.approx(0.25)


def test_npss_is_zero_for_the_same_spectrum_and_one_for_a_moved_peak():
    t = np.zeros((1, 4, 1))
    t[0, :, 0] = [1.0, 0.0, 0.0, 0.0]  # flat spectrum: power 1 at every frequency
    assert npss(t, t) == pytest.approx(0.0)
    assert npss(3.0 * t, t) == pytest.approx(0.0)  # the spectra are normalised: scale does not count
    const = np.ones((1, 4, 1))  # all power at frequency 0
    # cumulative spectra: flat (.25, .5, .75, 1) against (1, 1, 1, 1): L1 = .75 + .5 + .25 = 1.5
    assert npss(const, t) == pytest.approx(1.5)


def test_end_jumps_vanish_on_steady_motion_and_see_a_kink():
    c = np.zeros((10, 1, 3))
    c[:, 0, 0] = 10.0 * np.arange(10)  # 10 mm per frame, steady
    assert end_jumps_mm_s(c, 80.0, 3, 6) == pytest.approx(0.0)
    c[3:6, 0, 0] = 20.0  # the span [3, 6) held at frame 2's position
    # at frame 2: v2 - v1 = (20 - 20) - 10 = -10 mm/frame; at frame 6: v6 - v5 = 10 - (60 - 20) = -30
    assert end_jumps_mm_s(c, 80.0, 3, 6) == pytest.approx((10 + 30) / 2 * 80.0)
    with pytest.raises(ValueError, match="two known frames"):
        end_jumps_mm_s(c, 80.0, 1, 6)


def test_foot_skating_counts_only_the_span():
    joints = ("Hips", "LToe")
    c = np.zeros((20, 2, 3))
    c[:, 1, 0] = 2.0 * np.arange(20)  # the toe slides on the floor at 2 mm/frame = 160 mm/s
    span = np.zeros(20, dtype=bool)
    span[5:10] = True
    assert foot_skating_mm_s(c, joints, 80.0, span) == pytest.approx(160.0)
    c[5:10, 1, 2] = 300.0  # lifted in the span: no contact there
    c[:, 1, 0] = 0.0
    assert foot_skating_mm_s(c, joints, 80.0, span) == 0.0


# -- baselines and the cut choice ---------------------------------------------------------------------------------


def steady_window(n=40, J=3):
    """Joints turning at a steady 0.02 rad per frame about z, the root walking 5 mm per frame."""
    q = np.empty((n, J, 4))
    for j in range(J):
        q[:, j] = Rotation.from_rotvec(np.outer(0.02 * (j + 1) * np.arange(n), [0, 0, 1.0])).as_quat()
    p = np.zeros((n, 3))
    p[:, 0] = 5.0 * np.arange(n)
    p[:, 2] = 900.0
    return q, p


@pytest.mark.parametrize("name", ["slerp", "blend", "cubic"])
def test_baselines_reproduce_steady_motion(name):
    q, p = steady_window()
    m = baseline(name, 10, parents=(-1, 0, 1), cfg=InpaintConfig(window_frames=40, mask_frames=10))
    fq, fp = m.fill(q, p, 15, 25)
    assert geodesic_rad(fq, q).max() == pytest.approx(0.0, abs=1e-3 if name == "cubic" else 1e-9)
    assert np.abs(fp - p).max() == pytest.approx(0.0, abs=0.5 if name == "cubic" else 1e-9)


def test_zero_velocity_holds_and_the_cross_fade_starts_where_the_clip_before_ends():
    q, p = steady_window()
    zq, zp = ZeroVelocity(10).fill(q, p, 15, 25)
    assert np.allclose(zq[15:25], q[14]) and np.allclose(zp[15:25], p[14])
    q2 = q.copy()
    q2[25:] = q[24]  # the clip after stands still
    bq, _ = CrossFade(10).fill(q2, p, 15, 25)
    # its first frame is the clip before played on one frame, pulled 1/11 of the way to the standing pose
    assert geodesic_rad(bq[15, 1], q[15, 1]) == pytest.approx(geodesic_rad(q[15, 1], q[24, 1]) / 11, rel=1e-6)


def test_the_cut_moves_to_where_the_poses_either_side_agree():
    feats = np.zeros((60, 2, 3))
    feats[:, 1, 0] = 100.0 * np.sin(np.arange(60) / 3.0)  # a joint swinging
    feats[:, 1, 0][[29, 40]] = 0.0
    span = (30, 40)
    costs = {s: cut_cost(feats, 30 + s, 40 + s, 10) for s in range(-5, 6)}
    assert choose_shift(feats, span, list(range(-5, 6))) == min(costs, key=costs.get)
    assert choose_shift(feats, span, []) == 0


# -- training resumes from a checkpoint ---------------------------------------------------------------------------


def tiny_windows(n, seed):
    rng = np.random.default_rng(seed)
    j = rng.normal(size=(n, 8, 16)).astype(np.float32)
    j = j.reshape(n, 2, 4, 16)
    j /= np.linalg.norm(j, axis=2, keepdims=True)
    r = rng.normal(size=(n, 7, 16)).astype(np.float32)
    return Windows(j.reshape(n, 8, 16), r, [("t", i) for i in range(n)])


@pytest.mark.slow  # three tiny trainings: seconds
def test_training_resumes_from_a_checkpoint_exactly():
    torch.set_num_threads(1)
    cfg = InpaintConfig(
        window_frames=16, mask_frames=4, embed_dim=8, coder_layers=2, coder_width=4, unet_depth=2, unet_channels=2
    )
    tr, va = tiny_windows(24, 0), tiny_windows(6, 1)
    both = InpaintTrainConfig(epochs=3, batch_size=8, mask_choices=(2, 4))
    _, whole, _ = train_windows(tr, va, cfg, both)
    states: list[TrainState] = []
    train_windows(
        tr, va, cfg, InpaintTrainConfig(epochs=1, batch_size=8, mask_choices=(2, 4)), checkpoint=states.append
    )
    assert [s.meta["epoch"] for s in states] == [1]
    model, resumed, _ = train_windows(tr, va, cfg, both, resume=states[-1])
    assert [h["epoch"] for h in resumed] == [0, 1, 2, 3]
    assert [h["valid_loss"] for h in resumed] == pytest.approx([h["valid_loss"] for h in whole], rel=1e-6)
    assert [h["train_loss"] for h in resumed[1:]] == pytest.approx([h["train_loss"] for h in whole[1:]], rel=1e-6)


def test_a_time_budget_stops_after_an_epoch():
    cfg = InpaintConfig(
        window_frames=16, mask_frames=4, embed_dim=8, coder_layers=2, coder_width=4, unet_depth=2, unet_channels=2
    )
    _, hist, _ = train_windows(
        tiny_windows(16, 0), tiny_windows(4, 1), cfg, InpaintTrainConfig(epochs=50, batch_size=8, max_train_s=0.0)
    )
    assert [h["epoch"] for h in hist] == [0, 1]


# -- BVH rotation orders ----------------------------------------------------------------------------------------


def test_the_order_is_chosen_away_from_the_lock():
    # a wrist bent to x = 85..95 degrees: ZXY's middle angle passes +-90 and its Z and Y swing
    x = np.radians(np.linspace(85, 95, 50))
    r = Rotation.from_euler("ZXY", np.stack([np.full(50, 0.3), x, np.full(50, -0.2)], axis=1))
    order = choose_euler_order(r.as_quat())
    assert order != "ZXY"
    e = continuous_euler(r.as_euler(order, degrees=True)[:, None, :])[:, 0]
    assert np.abs(np.abs(e[:, 1]) - 90).min() > 30
    assert np.allclose(geodesic_rad(Rotation.from_euler(order, e, degrees=True).as_quat(), r.as_quat()), 0, atol=1e-9)


def test_euler_report_sees_a_flip():
    from choreo.dataset.mocap.io import BvhData

    x = np.linspace(80, 100, 41)
    zxy = Rotation.from_euler("ZXY", np.stack([np.full(41, 20.0), x, np.full(41, 10.0)], axis=1), degrees=True)
    with pytest.warns(UserWarning, match="Gimbal lock"):  # scipy itself sees the lock
        e = continuous_euler(zxy.as_euler("ZXY", degrees=True)[:, None, :])[:, 0]
    b = BvhData(("Hips",), (-1,), np.zeros((1, 3)), (("Zrotation", "Xrotation", "Yrotation"),), 1 / 80, e)
    rep = euler_report(b)
    assert rep["near_lock"] > 0 and rep["max_excess_deg"] > 5 and rep["max_joint_turn_deg"] < 1
