"""Synthetic Plug-in Gait markers from a KNOWN skeleton with known joint rotations.

Markers are placed rigidly in each segment's frame exactly where the solver's
definitions (choreo.dataset.mocap.skeleton) put them relative to the joint centres, so a
correct solver recovers the generating rotations. Units mm; lab z up.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from choreo.dataset.mocap import skeleton as sk

PW, PD = 240.0, 150.0  # pelvis width and depth [mm]
S = sk.SolveSettings()
R_MK = S.marker_diameter_mm / 2
D_KNEE, D_ANKLE, D_ELBOW = S.knee_width_mm / 2 + R_MK, S.ankle_width_mm / 2 + R_MK, S.elbow_width_mm / 2 + R_MK
HIP = sk.harrington_hip_mm(PW, PD)  # (2, 3) in the pelvis frame
HIPS_IN_PELVIS = HIP.mean(axis=0)  # root joint, relative to mid-ASIS


def offsets() -> dict[str, np.ndarray]:
    """Rest offset of each joint from its parent, parent segment frame [mm]."""
    o = {"Hips": np.zeros(3)}
    for k, s in enumerate("LR"):
        lat = 1.0 if s == "L" else -1.0
        o[f"{s}Hip"] = HIP[k] - HIPS_IN_PELVIS
        o[f"{s}Knee"] = np.array([0.0, 0.0, -420.0])
        o[f"{s}Ankle"] = np.array([0.0, 0.0, -400.0])
        o[f"{s}Toe"] = np.array([150.0, 0.0, -60.0])
        o[f"{s}Shoulder"] = np.array([0.0, lat * 170.0, 240.0])
        o[f"{s}Elbow"] = np.array([0.0, 0.0, -300.0])
        o[f"{s}Wrist"] = np.array([0.0, 0.0, -250.0])
        o[f"{s}Hand"] = np.array([0.0, 0.0, -80.0])
    o["Spine"] = np.array([-20.0, 0.0, 180.0])
    o["Neck"] = np.array([0.0, 0.0, 280.0])
    o["Head"] = np.array([10.0, 0.0, 150.0])
    return o


def random_rotations(n: int, seed: int = 0, max_deg: float = 35.0) -> np.ndarray:
    """(n, n_joints, 4) local rotations (x, y, z, w): smooth random motion; elbows hinge + twist only."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)[:, None]
    J = len(sk.JOINTS)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, J, 1))
    for k, j in enumerate(sk.JOINTS):
        if j.segment is None:
            continue
        a, f, ph = rng.uniform(-1, 1, 3), rng.uniform(0.5, 2.0, 3), rng.uniform(0, 2 * np.pi, 3)
        ang = max_deg * a * np.sin(2 * np.pi * f * t + ph)  # (n, 3) [deg]
        if j.name.endswith("Elbow"):
            # A hinge: flexion about y, kept above 30 degrees (forearm forward), plus twist about z.
            flex = -(60.0 + 25.0 * np.sin(2 * np.pi * f[0] * t[:, 0] + ph[0]))
            r = Rotation.from_euler("YZ", np.stack([flex, ang[:, 2]], axis=1), degrees=True)
        elif j.name.endswith("Wrist"):
            # The hand's frame takes its y from the forearm's wrist bar, so the solver models
            # no axial twist at the wrist: flexion about y, then deviation about x.
            r = Rotation.from_euler("YX", ang[:, :2], degrees=True)
        elif j.name == "Hips":
            yaw = 180.0 * np.sin(2 * np.pi * 0.3 * t[:, 0])
            r = Rotation.from_euler("ZYX", np.stack([yaw, ang[:, 1] / 3, ang[:, 0] / 3], axis=1), degrees=True)
        else:
            r = Rotation.from_euler("XYZ", ang, degrees=True)
        q[:, k] = r.as_quat()
    return q


def markers(local_quat: np.ndarray, root_mm: np.ndarray | None = None) -> tuple[np.ndarray, sk.SkeletonMotion]:
    """(n, 41, 3) markers in role order and the true motion they come from."""
    n = local_quat.shape[0]
    o = offsets()
    off = np.stack([o[j.name] for j in sk.JOINTS])
    root = np.zeros((n, 3)) + [0.0, 0.0, 1000.0] if root_mm is None else root_mm
    pos = sk.forward_kinematics(sk.PARENTS, off, local_quat, root)  # (n, J, 3)
    G: dict[str, Rotation] = {}
    for k, j in enumerate(sk.JOINTS):
        r = Rotation.from_quat(local_quat[:, k])
        G[j.name] = r if j.parent is None else G[j.parent] * r
    P = {j.name: pos[:, k] for k, j in enumerate(sk.JOINTS)}
    seg = {j.segment: G[j.name] for j in sk.JOINTS if j.segment}
    M: dict[str, np.ndarray] = {}

    def put(name: str, segment: str, origin: np.ndarray, local) -> None:
        M[name] = origin + seg[segment].apply(np.asarray(local, dtype=float))

    mid_asis = P["Hips"] - seg["pelvis"].apply(HIPS_IN_PELVIS)
    put("LFWT", "pelvis", mid_asis, [0, PW / 2, 0])
    put("RFWT", "pelvis", mid_asis, [0, -PW / 2, 0])
    put("LBWT", "pelvis", mid_asis, [-PD, 45, 0])
    put("RBWT", "pelvis", mid_asis, [-PD, -45, 0])
    for s in "LR":
        lat = 1.0 if s == "L" else -1.0
        put(f"{s}KNE", f"{s}thigh", P[f"{s}Knee"], [0, lat * D_KNEE, 0])
        put(f"{s}THI", f"{s}thigh", P[f"{s}Knee"], [0, lat * 70, 200])
        put(f"{s}ANK", f"{s}shank", P[f"{s}Ankle"], [0, lat * D_ANKLE, 0])
        put(f"{s}SHN", f"{s}shank", P[f"{s}Ankle"], [0, lat * 60, 200])
        put(f"{s}TOE", f"{s}foot", P[f"{s}Ankle"], [150, 0, -60])
        put(f"{s}HEE", f"{s}foot", P[f"{s}Ankle"], [-50, 0, -60])
        put(f"{s}MT5", f"{s}foot", P[f"{s}Ankle"], [100, lat * 40, -60])
        M[f"{s}SHO"] = P[f"{s}Shoulder"] + seg["thorax"].apply([0, 0, S.shoulder_offset_mm + R_MK])
        put(f"{s}ELB", f"{s}upperarm", P[f"{s}Elbow"], [0, lat * D_ELBOW, 0])
        put(f"{s}UPA", f"{s}upperarm", P[f"{s}Elbow"], [0, lat * 60, 150])
        put(f"{s}WRA", f"{s}forearm", P[f"{s}Wrist"], [0, lat * 30, 0])
        put(f"{s}WRB", f"{s}forearm", P[f"{s}Wrist"], [0, -lat * 30, 0])
        put(f"{s}FRM", f"{s}forearm", P[f"{s}Wrist"], [0, lat * 40, 120])
        put(f"{s}FIN", f"{s}hand", P[f"{s}Wrist"], [0, 0, -80])
    put("T10", "thorax", P["Spine"], [-90, 0, -10])
    put("STRN", "thorax", P["Spine"], [90, 0, 10])
    put("C7", "thorax", P["Spine"], [-80, 0, 290])
    put("CLAV", "thorax", P["Spine"], [80, 0, 270])
    put("RBAC", "thorax", P["Spine"], [-90, -60, 200])
    for name, loc in {
        "LFHD": [100, 70, 150],
        "RFHD": [100, -70, 150],
        "LBHD": [-80, 70, 150],
        "RBHD": [-80, -70, 150],
    }.items():
        put(name, "head", P["Neck"], loc)
    arr = np.stack([M[r] for r in sk.PLUG_IN_GAIT_ROLES], axis=1)
    truth = sk.SkeletonMotion(sk.JOINT_NAMES, sk.PARENTS, off, local_quat, root, pos, 80.0)
    return arr, truth


def angle_error_deg(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Angle of the rotation between two quaternion arrays [deg]."""
    return np.degrees(
        (Rotation.from_quat(q_a.reshape(-1, 4)).inv() * Rotation.from_quat(q_b.reshape(-1, 4))).magnitude()
    ).reshape(q_a.shape[:-1])
