"""Where to cut: each junction's transition span moved to where the poses either side of it agree best.

After motion graphs (Kovar, Gleicher and Pighin 2002), which cut between
clips where two frames' point clouds are closest: here the span a transition
fills, ``n`` frames across a junction, may move by up to ``margin`` frames
(still covering the junction, inside the two clips) so that the known frame
before it and the known frame after it are the closest pair by
:func:`cut_cost`: the mean distance of the joint centres, each pose taken
relative to its root and turned to face +x (:func:`pose_features`), plus the
mismatch of their velocities carried over half the span (a fill that starts
and ends at similar poses moving alike has least to make up).
"""

from __future__ import annotations

import numpy as np

from choreo.baselines.motion.rotations import yaw_rad


def pose_features(centres_mm: np.ndarray, root_quat: np.ndarray) -> np.ndarray:
    """(n, J, 3) joint centres relative to the root and turned so the root faces +x: a pose that does not depend
    on where in the room, or facing where, it is danced (``centres_mm`` (n, J, 3), ``root_quat`` (n, 4))."""
    from scipy.spatial.transform import Rotation

    rel = centres_mm - centres_mm[:, :1]
    yaw = yaw_rad(root_quat)
    turn = Rotation.from_rotvec(np.outer(-yaw, [0.0, 0.0, 1.0]))
    return np.stack([turn[i].apply(rel[i]) for i in range(len(rel))])


def cut_cost(feats: np.ndarray, a: int, b: int, n_frames: int) -> float:
    """Motion-graph distance of cutting from frame ``a - 1`` to frame ``b`` over ``n_frames`` filled ones: the
    mean joint distance of the two poses [mm] plus the velocity mismatch carried over half the span.

    ``feats`` (n, J, 3) from :func:`pose_features`; needs frames ``a - 2`` and ``b + 1``.
    """
    pa, pb = feats[a - 1], feats[b]
    va, vb = feats[a - 1] - feats[a - 2], feats[b + 1] - feats[b]  # [mm/frame]
    pose = np.linalg.norm(pa - pb, axis=-1).mean()
    vel = np.linalg.norm(va - vb, axis=-1).mean() * n_frames / 2
    return float(pose + vel)


def choose_shift(feats: np.ndarray, span: tuple[int, int], allowed: list[int]) -> int:
    """The shift of ``allowed`` whose span ``[a + s, b + s)`` has the lowest :func:`cut_cost` (the first on ties;
    0 when none is allowed)."""
    a, b = span
    best, best_cost = 0, np.inf
    for s in allowed:
        if a + s - 2 < 0 or b + s + 1 >= len(feats):
            continue
        c = cut_cost(feats, a + s, b + s, b - a)
        if c < best_cost - 1e-9:
            best, best_cost = s, c
    return best
