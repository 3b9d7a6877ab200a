"""Motion metrics: transitions against ground truth, and whole dances against their music.

Each metric validates its input and returns plain numbers; the settings are
returned with them (``signature``) so that a table can print them beside it.

* **geodesic distance per frame** (the paper's Table 2): the angle of the
  rotation between predicted and true joint rotations, ``||log(R R_hat^T)||_2``
  [rad], averaged over the masked frames and the rotating joints (end sites
  carry no rotation and are left out);
* **beat alignment**: the share of the music's beats inside the dance that have
  a kinematic beat (:func:`choreo.dataset.mocap.beats.detect` on the wrist and ankle
  centres) within ``tolerance_s``; 1 is every beat marked by a deceleration;
* **foot sliding**: the mean horizontal speed [mm/s] of each toe over the
  frames it is in contact, contact meaning the toe within ``contact_mm`` of the
  dance's floor (the 2nd percentile of toe heights) and moving up or down
  slower than ``vertical_mm_s``;
* **velocity jumps**: ``|v_k - v_(k-1)|`` of the joint centres [mm/s], averaged
  over joints, at the frames either side of each junction against every other
  frame (within clips).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from choreo.baselines.motion.rotations import geodesic_rad
from choreo.dataset.mocap import beats as kbeats


def _check(a: np.ndarray, name: str, ndim: int, last: int) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != ndim or a.shape[-1] != last:
        raise ValueError(f"{name} must have {ndim} axes, the last of {last}, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} holds NaN or infinite values; fill gaps first")
    return a


def geodesic_per_frame(
    pred_quat: np.ndarray, true_quat: np.ndarray, mask: np.ndarray, rotating: np.ndarray | None = None
) -> float:
    """Mean geodesic distance [rad] over the masked frames and rotating joints of ``(n, J, 4)`` quaternion tracks.

    ``mask`` (n,) bool marks the frames scored; ``rotating`` (J,) bool the joints
    (default: all). Did you pass Euler angles? They have 3 components, not 4.
    """
    p, t = _check(pred_quat, "pred_quat", 3, 4), _check(true_quat, "true_quat", 3, 4)
    if p.shape != t.shape:
        raise ValueError(f"predicted and true motions differ in shape: {p.shape} vs {t.shape}")
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (p.shape[0],) or not mask.any():
        raise ValueError(
            f"mask must be (n_frames,) = ({p.shape[0]},) with at least one frame set, got {mask.shape}, "
            f"{int(mask.sum())} set"
        )
    joints = np.ones(p.shape[1], dtype=bool) if rotating is None else np.asarray(rotating, dtype=bool)
    return float(geodesic_rad(p[mask][:, joints], t[mask][:, joints]).mean())


@dataclass(frozen=True)
class BeatAlignment:
    share: float  # musical beats with a kinematic beat within tolerance
    n_music_beats: int
    n_kinematic_beats: int
    signature: str


def beat_alignment(
    joint_centres_mm: np.ndarray,
    joints: tuple[str, ...],
    fps: float,
    start_s: float,
    music_beats_s: np.ndarray,
    tolerance_s: float = 0.1,
) -> BeatAlignment:
    """Beat alignment of a dance (see the module docstring); the dance's frame 0 is at ``start_s`` on the music's clock
    [s]."""
    c = np.asarray(joint_centres_mm, dtype=np.float64)
    if c.ndim != 3 or c.shape[1] != len(joints):
        raise ValueError(f"joint centres must be (n_frames, {len(joints)}, 3), got {c.shape}")
    if not fps > 0:
        raise ValueError(f"frame rate must be positive, got {fps}; did you pass a frame period?")
    idx = [joints.index(e) for e in ("LWrist", "RWrist", "LAnkle", "RAnkle") if e in joints]
    kb = kbeats.detect(c[:, idx], fps)
    kt = start_s + kb.frames / fps
    end_s = start_s + c.shape[0] / fps
    mb = np.asarray(music_beats_s, dtype=np.float64)
    mb = mb[(mb >= start_s) & (mb < end_s)]
    sig = f"beat-alignment/1 tolerance_s={tolerance_s:g} detector={kbeats.METHOD} effectors=wrist,ankle centres"
    if mb.size == 0:
        return BeatAlignment(0.0, 0, int(kt.size), sig)
    hit = np.min(np.abs(mb[:, None] - kt[None, :]), axis=1) <= tolerance_s if kt.size else np.zeros(mb.size, dtype=bool)
    return BeatAlignment(float(hit.mean()), int(mb.size), int(kt.size), sig)


def foot_sliding_mm_s(
    joint_centres_mm: np.ndarray,
    joints: tuple[str, ...],
    fps: float,
    contact_mm: float = 50.0,
    vertical_mm_s: float = 100.0,
) -> float:
    """Mean horizontal toe speed in contact [mm/s] (see the module docstring); 0 when no frame is in contact."""
    c = np.asarray(joint_centres_mm, dtype=np.float64)
    if not fps > 0:
        raise ValueError(f"frame rate must be positive, got {fps}")
    feet = [joints.index(t) for t in ("LToe", "RToe") if t in joints]
    if not feet or c.shape[0] < 2:
        return 0.0
    toes = c[:, feet]  # (n, 2, 3)
    floor = float(np.nanpercentile(toes[..., 2], 2))
    v = np.gradient(toes, axis=0) * fps  # (n, 2, 3) [mm/s]
    contact = (toes[..., 2] < floor + contact_mm) & (np.abs(v[..., 2]) < vertical_mm_s)
    if not contact.any():
        return 0.0
    return float(np.linalg.norm(v[..., :2], axis=-1)[contact].mean())


@dataclass(frozen=True)
class VelocityJumps:
    at_junctions_mm_s: float  # mean |dv| at junction frames [mm/s]
    within_clips_mm_s: float  # mean |dv| elsewhere [mm/s]
    n_junctions: int

    @property
    def ratio(self) -> float:
        return self.at_junctions_mm_s / self.within_clips_mm_s if self.within_clips_mm_s > 0 else float("inf")


def velocity_jumps(joint_centres_mm: np.ndarray, fps: float, junctions: tuple[int, ...] | list[int]) -> VelocityJumps:
    """Joint-velocity jumps at junctions against within clips (see the module docstring)."""
    c = _check(joint_centres_mm, "joint_centres_mm", 3, 3)
    if not fps > 0:
        raise ValueError(f"frame rate must be positive, got {fps}")
    v = np.diff(c, axis=0) * fps  # v[k] between frames k and k+1 [mm/s]
    dv = np.linalg.norm(np.diff(v, axis=0), axis=-1).mean(axis=1)  # dv[i] = |v_(i+1) - v_i|, at frame i + 1
    at = np.zeros(dv.size, dtype=bool)
    n = 0
    for j in junctions:
        n += 1 <= j < c.shape[0]  # a jump between frames j-1 and j changes v_(j-1): it shows in dv at frames j-1 and j
        for k in (j - 2, j - 1):
            if 0 <= k < dv.size:
                at[k] = True
    within = float(dv[~at].mean()) if (~at).any() else 0.0
    return VelocityJumps(float(dv[at].mean()) if at.any() else 0.0, within, int(n))
