"""The solver recovers known joint rotations from synthetic markers; FK reproduces joint centres."""

from __future__ import annotations

import mocap_synth as synth
import numpy as np
import pytest

from choreo.dataset.mocap import skeleton as sk


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_solve_recovers_known_rotations(seed):
    q = synth.random_rotations(240, seed=seed)
    markers, truth = synth.markers(q)
    m = sk.solve(markers, 80.0)
    err = synth.angle_error_deg(m.local_quat, truth.local_quat)  # (n_frames, n_joints)
    assert err.max() < 1.0, {j: float(err[:, k].max()) for k, j in enumerate(m.joints)}
    np.testing.assert_allclose(m.joint_centres_mm, truth.joint_centres_mm, atol=1e-6)
    np.testing.assert_allclose(m.offsets_mm, truth.offsets_mm, atol=1e-6)
    assert m.unsolved == ()


def test_solve_with_marker_noise_stays_within_one_degree():
    q = synth.random_rotations(240, seed=3)
    markers, truth = synth.markers(q)
    noisy = markers + np.random.default_rng(0).normal(0, 0.1, markers.shape)  # 0.1 mm, a good optical system
    err = synth.angle_error_deg(sk.solve(noisy, 80.0).local_quat, truth.local_quat)
    assert np.percentile(err, 99) < 1.0


def test_forward_kinematics_reproduces_joint_centres():
    markers, truth = synth.markers(synth.random_rotations(120, seed=4))
    m = sk.solve(markers, 80.0)
    assert sk.fk_error_mm(m).max() < 1e-6
    assert set(sk.bone_lengths_mm(m)) == set(sk.JOINT_NAMES) - {"Hips"}


def test_missing_marker_degrades_gracefully():
    markers, truth = synth.markers(synth.random_rotations(100, seed=5))
    markers[:, sk.PLUG_IN_GAIT_ROLES.index("RFIN")] = np.nan  # as in the release's 22.c3d
    m = sk.solve(markers, 80.0, source="22.c3d")
    k = m.joints.index("RWrist")
    assert np.isnan(m.local_quat[:, k]).all()
    others = [i for i, j in enumerate(m.joints) if j not in ("RWrist", "RHand")]
    err = synth.angle_error_deg(m.local_quat[:, others], truth.local_quat[:, others])
    assert err.max() < 1.0
    assert any("RWrist" in u and "RFIN" in u for u in m.unsolved)


def test_heading_follows_the_pelvis():
    q = synth.random_rotations(50, seed=6)
    markers, truth = synth.markers(q)
    m = sk.solve(markers, 80.0)
    from scipy.spatial.transform import Rotation

    fwd = Rotation.from_quat(q[:, 0]).apply([1.0, 0, 0])
    np.testing.assert_allclose(m.heading_deg(), np.degrees(np.arctan2(fwd[:, 1], fwd[:, 0])), atol=1e-6)


def test_harrington_regression_values():
    # Harrington et al. 2007: x = -0.24 PD - 9.9, z = -0.30 PW - 10.9, y = 0.33 PW + 7.3 (mm)
    h = sk.harrington_hip_mm(250.0, 160.0)
    np.testing.assert_allclose(h[0], [-0.24 * 160 - 9.9, 0.33 * 250 + 7.3, -0.30 * 250 - 10.9])
    np.testing.assert_allclose(h[1], h[0] * [1, -1, 1])


def test_no_template_matches_without_mapping():
    labels = ("HeadF", "HeadB", "Chest", "Hip1", "Hip2")
    with pytest.raises(sk.TemplateError, match="no skeleton template matches.*--mapping"):
        sk.resolve_roles(labels, source="other.c3d")


def test_mapping_names_roles():
    labels = tuple(f"m{i}" for i in range(41))
    mapping = {r: f"m{i}" for i, r in enumerate(sk.PLUG_IN_GAIT_ROLES)}
    roles = sk.resolve_roles(labels, mapping)
    assert roles["LFHD"] == 0 and roles["RMT5"] == 40
    with pytest.raises(sk.TemplateError, match="not in the file"):
        sk.resolve_roles(labels, {**mapping, "LFHD": "nope"})
    with pytest.raises(sk.TemplateError, match="roles \\['XYZ'\\]"):
        sk.resolve_roles(labels, {**mapping, "XYZ": "m0"})


def test_current_plug_in_gait_names_are_aliases():
    labels = [
        ("LASI" if r == "LFWT" else "RASI" if r == "RFWT" else "LPSI" if r == "LBWT" else "RPSI" if r == "RBWT" else r)
        for r in sk.PLUG_IN_GAIT_ROLES
    ]
    roles = sk.resolve_roles(labels)
    assert roles["LFWT"] == labels.index("LASI")


def test_settings_hash_changes_with_settings_and_mapping():
    a = sk.SolveSettings()
    assert a.settings_hash() == sk.SolveSettings().settings_hash()
    assert a.settings_hash() != sk.SolveSettings(knee_width_mm=110).settings_hash()
    assert a.settings_hash() != a.settings_hash({"LFHD": "x"})
