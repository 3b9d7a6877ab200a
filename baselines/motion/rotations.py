"""Slerp and geodesic distance on unit quaternions ``(..., 4)``, scalar-last, via scipy's ``Rotation``."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def _flat(q: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1] != 4:
        raise ValueError(f"quaternions have 4 components (x, y, z, w) in the last axis, got shape {q.shape}")
    return q.reshape(-1, 4), q.shape[:-1]


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical linear interpolation ``q0 -> q1`` at fractions ``t`` (0 gives q0, 1 gives q1), elementwise.

    ``q0``, ``q1`` (..., 4) and ``t`` broadcast against each other's leading
    axes; the path is the shorter arc. It is ``q0 * exp(t * log(q0^-1 q1))``,
    computed with scipy's rotation-vector maps.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    lead = np.broadcast_shapes(q0.shape[:-1], q1.shape[:-1], t.shape)
    a, _ = _flat(np.broadcast_to(q0, (*lead, 4)))
    b, _ = _flat(np.broadcast_to(q1, (*lead, 4)))
    w = np.broadcast_to(t, lead).reshape(-1)
    ra = Rotation.from_quat(a)
    rel = (ra.inv() * Rotation.from_quat(b)).as_rotvec()  # shortest arc: |rotvec| <= pi
    return (ra * Rotation.from_rotvec(rel * w[:, None])).as_quat().reshape(*lead, 4)


def slerp_track(q: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(len(frames), J, 4) of a track ``q`` (n, J, 4) read at fractional frame positions (clamped to [0, n-1])."""
    n, J = q.shape[:2]
    f = np.clip(np.asarray(frames, dtype=np.float64), 0.0, n - 1)
    if n == 1:
        return np.repeat(q[:1], f.size, axis=0)
    out = np.empty((f.size, J, 4))
    keys = np.arange(n, dtype=np.float64)
    for j in range(J):
        out[:, j] = Slerp(keys, Rotation.from_quat(q[:, j]))(f).as_quat()
    return out


def geodesic_rad(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """(...,) angle of the rotation between ``qa`` and ``qb`` [rad], in [0, pi].

    It is ``||log(R_a R_b^T)||_2`` with the log map read as a rotation vector
    (the paper's geodesic distance, Gui et al. 2018); the Frobenius norm of the
    skew matrix is sqrt(2) times this.
    """
    a, lead = _flat(np.broadcast_to(qa, np.broadcast_shapes(np.shape(qa), np.shape(qb))))
    b, _ = _flat(np.broadcast_to(qb, np.broadcast_shapes(np.shape(qa), np.shape(qb))))
    return (Rotation.from_quat(a).inv() * Rotation.from_quat(b)).magnitude().reshape(lead)


def hemisphere_continuous(q: np.ndarray) -> np.ndarray:
    """``q`` (n, J, 4) with signs flipped so consecutive frames lie on the same hemisphere (q and -q are one rotation).

    Networks see quaternion components as numbers: a sign flip between frames
    would look like a jump that the rotation does not make.
    """
    out = np.array(q, dtype=np.float64, copy=True)
    for k in range(1, out.shape[0]):
        flip = np.sum(out[k] * out[k - 1], axis=-1) < 0
        out[k, flip] *= -1.0
    return out


def yaw_rad(q_root: np.ndarray) -> np.ndarray:
    """(n,) heading of root rotations (n, 4): azimuth of the segment's x axis in the lab xy plane [rad]."""
    fwd = Rotation.from_quat(q_root).apply([1.0, 0.0, 0.0])
    return np.arctan2(fwd[:, 1], fwd[:, 0])


def about_z(angle_rad: float) -> Rotation:
    """The rotation by ``angle_rad`` about the lab's vertical (z) axis."""
    return Rotation.from_rotvec([0.0, 0.0, float(angle_rad)])
