"""A solved skeleton as BVH: axes (lab z up -> BVH y up), Euler channels, and joint positions of parsed BVH.

The BVH text itself is written and parsed by :mod:`choreo.dataset.mocap.io`; this
module converts between :class:`choreo.dataset.mocap.skeleton.SkeletonMotion` and the
in-memory :class:`choreo.dataset.mocap.io.BvhData`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from choreo.dataset.mocap.gaps import hold_nearest
from choreo.dataset.mocap.io import BvhData
from choreo.dataset.mocap.skeleton import SkeletonMotion

# The C3D lab frame is z up; BVH (and Blender's BVH importer defaults) are y up, -z forward
# of the viewer: lab (x, y, z) -> BVH (x, z, -y), a proper rotation.
LAB_TO_BVH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
BVH_ROTATION_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")  # R = Rz @ Rx @ Ry, scipy intrinsic 'ZXY'


def to_bvh(motion: SkeletonMotion, unit_per_mm: float = 0.1) -> BvhData:
    """:class:`choreo.dataset.mocap.io.BvhData` of a skeleton motion, y up, lengths in mm x ``unit_per_mm``.

    The default writes centimetres. Frames where a rotation (or the root) was not
    solved hold the nearest solved frame's value; a joint never solved keeps its
    rest pose (identity) and, when its offset is unknown, a zero offset.
    """
    n, J = motion.local_quat.shape[:2]
    C = Rotation.from_matrix(LAB_TO_BVH)
    end = motion.is_end_site
    # BVH names end sites by position only; the parser names them '<parent>_end'.
    names = tuple(f"{motion.joints[motion.parents[j]]}_end" if end[j] else motion.joints[j] for j in range(J))
    offsets = np.nan_to_num(motion.offsets_mm @ LAB_TO_BVH.T) * unit_per_mm
    channels: list[tuple[str, ...]] = []
    columns: list[np.ndarray] = []
    for j in range(J):
        if end[j]:
            channels.append(())
            continue
        q = motion.local_quat[:, j]
        good = np.isfinite(q).all(axis=1)
        q = hold_nearest(q, good, np.array([0.0, 0.0, 0.0, 1.0]))
        r = C * Rotation.from_quat(q) * C.inv()  # the same rotation, expressed in BVH axes
        euler = r.as_euler("ZXY", degrees=True)  # (n, 3) in channel order Z, X, Y
        if motion.parents[j] < 0:
            root = motion.root_position_mm
            root = hold_nearest(root, np.isfinite(root).all(axis=1), np.zeros(3))
            columns.append(root @ LAB_TO_BVH.T * unit_per_mm)
            channels.append(("Xposition", "Yposition", "Zposition", *BVH_ROTATION_CHANNELS))
        else:
            channels.append(BVH_ROTATION_CHANNELS)
        columns.append(euler)
    data = np.concatenate(columns, axis=1) if columns else np.zeros((n, 0))
    return BvhData(names, tuple(motion.parents), offsets, tuple(channels), 1.0 / motion.frame_rate_hz, data)


def bvh_positions(b: BvhData) -> np.ndarray:
    """(n_frames, n_joints, 3) joint positions of parsed BVH data, in its own axes and units.

    Reads each joint's channels in the order the file lists them (any order of
    X/Y/Z rotations and positions), so it checks an exporter's channel order.
    """
    n = b.motion.shape[0]
    J = len(b.names)
    out = np.zeros((n, J, 3))
    glob: list[Rotation] = []
    col = 0
    for j in range(J):
        ch = b.channels[j]
        vals = b.motion[:, col : col + len(ch)]
        col += len(ch)
        rot_axes = "".join(c[0] for c in ch if c.endswith("rotation"))
        rot_vals = (
            np.stack([vals[:, k] for k, c in enumerate(ch) if c.endswith("rotation")], axis=1)
            if rot_axes
            else np.zeros((n, 0))
        )
        local = Rotation.from_euler(rot_axes.upper(), rot_vals, degrees=True) if rot_axes else Rotation.identity(n)
        trans = np.zeros((n, 3))
        for k, c in enumerate(ch):
            if c.endswith("position"):
                trans[:, "XYZ".index(c[0])] = vals[:, k]
        p = b.parents[j]
        if p < 0:
            out[:, j] = b.offsets[j] + trans
            glob.append(local)
        else:
            out[:, j] = out[:, p] + glob[p].apply(b.offsets[j]) + trans
            glob.append(glob[p] * local)
    return out
