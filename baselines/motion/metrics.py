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


# -- in-betweening metrics (LaFAN1: Harvey et al. 2020, "Robust motion in-betweening") -------------------------
#
# Scored on the frames of a filled span against the recording's own. Global rotations and positions come from
# forward kinematics of the local rotations (:func:`global_quat`,
# :func:`choreo.dataset.mocap.skeleton.forward_kinematics`).


def global_quat(parents: tuple[int, ...], local_quat: np.ndarray) -> np.ndarray:
    """(n, J, 4) rotations of each joint in the lab frame: its parents' local rotations composed with its own
    (parents listed before their children, as every skeleton here is)."""
    from scipy.spatial.transform import Rotation

    q = _check(local_quat, "local_quat", 3, 4)
    n, J = q.shape[:2]
    if len(parents) != J:
        raise ValueError(f"{len(parents)} parents for {J} joints")
    out = np.empty_like(q)
    for j, p in enumerate(parents):
        if p >= j:
            raise ValueError(f"joint {j}'s parent {p} comes after it; order the joints parents first")
        r = Rotation.from_quat(q[:, j])
        out[:, j] = (Rotation.from_quat(out[:, p]) * r).as_quat() if p >= 0 else r.as_quat()
    return out


def l2q(pred_global_quat: np.ndarray, true_global_quat: np.ndarray) -> float:
    """LaFAN1's L2Q: the mean over frames of the L2 norm, over all joints and components, of the difference of
    global quaternions ``(n, J, 4)``; each predicted quaternion takes the sign nearer the true one (q and -q are one
    rotation, and the benchmark removes such flips before it scores)."""
    p, t = _check(pred_global_quat, "pred_global_quat", 3, 4), _check(true_global_quat, "true_global_quat", 3, 4)
    if p.shape != t.shape or p.shape[0] == 0:
        raise ValueError(f"quaternion tracks must agree in shape and hold frames: {p.shape} vs {t.shape}")
    p = np.where((np.sum(p * t, axis=-1) < 0)[..., None], -p, p)
    return float(np.sqrt(((p - t) ** 2).sum(axis=(1, 2))).mean())


def l2p(pred_centres_mm: np.ndarray, true_centres_mm: np.ndarray, root: int = 0) -> float:
    """L2P [m]: the mean over frames of the L2 norm, over all joints and axes, of the difference of root-relative
    joint centres ``(n, J, 3)`` [mm] (each frame's joint ``root`` subtracted). LaFAN1 standardises positions by
    its training set's statistics; metres keep the figure readable without one."""
    p, t = _check(pred_centres_mm, "pred_centres_mm", 3, 3), _check(true_centres_mm, "true_centres_mm", 3, 3)
    if p.shape != t.shape or p.shape[0] == 0:
        raise ValueError(f"joint centre tracks must agree in shape and hold frames: {p.shape} vs {t.shape}")
    d = (p - p[:, root : root + 1]) - (t - t[:, root : root + 1])
    return float(np.sqrt((d**2).sum(axis=(1, 2))).mean() / 1000.0)


def npss(pred: np.ndarray, true: np.ndarray) -> float:
    """Normalized power spectrum similarity (Gopalakrishnan et al. 2019) of ``(B, T, F)`` sequences, as LaFAN1's
    benchmark computes it (its ``fast_npss``): per sequence and feature, the power of the real part of the FFT over
    time, normalised to sum 1; the earth mover's distance between the cumulative spectra (L1 over frequency);
    averaged over sequences and features weighted by each true feature's share of its sequence's power. 0: the
    same spectra. A feature without power in the truth gets no weight."""
    p, t = np.asarray(pred, dtype=np.float64), np.asarray(true, dtype=np.float64)
    if p.shape != t.shape or p.ndim != 3 or p.shape[1] < 2:
        raise ValueError(f"NPSS compares (B, T, F) sequences of at least 2 frames, got {p.shape} and {t.shape}")
    if not (np.isfinite(p).all() and np.isfinite(t).all()):
        raise ValueError("NPSS input holds NaN or infinite values")
    gp = np.real(np.fft.fft(t, axis=1)) ** 2  # (B, T, F)
    pp = np.real(np.fft.fft(p, axis=1)) ** 2
    gt_tot, pr_tot = gp.sum(axis=1), pp.sum(axis=1)  # (B, F)
    weights = gt_tot / np.maximum(gt_tot.sum(axis=1, keepdims=True), 1e-300)
    gn = gp / np.maximum(gt_tot[:, None, :], 1e-300)
    pn = pp / np.maximum(pr_tot[:, None, :], 1e-300)
    emd = np.abs(np.cumsum(pn, axis=1) - np.cumsum(gn, axis=1)).sum(axis=1)  # (B, F)
    if weights.sum() <= 0:
        return 0.0
    return float(np.average(emd, weights=weights))


def foot_skating_mm_s(
    centres_mm: np.ndarray,
    joints: tuple[str, ...],
    fps: float,
    frames: np.ndarray,
    contact_mm: float = 50.0,
    vertical_mm_s: float = 100.0,
) -> float:
    """Foot skating of a span: :func:`foot_sliding_mm_s`'s contact rule on the window ``centres_mm`` (n, J, 3),
    the floor its own 2nd percentile of toe heights, averaged over the frames ``frames`` (n,) bool only; 0 when no
    toe is in contact there."""
    c = _check(centres_mm, "centres_mm", 3, 3)
    m = np.asarray(frames, dtype=bool)
    if m.shape != (c.shape[0],):
        raise ValueError(f"frames must be ({c.shape[0]},) bool, got {m.shape}")
    feet = [joints.index(t) for t in ("LToe", "RToe") if t in joints]
    if not feet or c.shape[0] < 2 or not fps > 0:
        return 0.0
    toes = c[:, feet]
    floor = float(np.percentile(toes[..., 2], 2))
    v = np.gradient(toes, axis=0) * fps
    contact = (toes[..., 2] < floor + contact_mm) & (np.abs(v[..., 2]) < vertical_mm_s) & m[:, None]
    return float(np.linalg.norm(v[..., :2], axis=-1)[contact].mean()) if contact.any() else 0.0


def accelerations_mm_s(centres_mm: np.ndarray, fps: float) -> np.ndarray:
    """(n,) ``|v_k - v_(k-1)|`` [mm/s] at each frame k, averaged over joints, with ``v_k`` the velocity from
    frame k to k+1; 0 at the first and last frames, where one of the two is missing."""
    c = _check(centres_mm, "centres_mm", 3, 3)
    out = np.zeros(c.shape[0])
    if c.shape[0] >= 3:
        v = np.diff(c, axis=0) * fps
        out[1:-1] = np.linalg.norm(np.diff(v, axis=0), axis=-1).mean(axis=1)
    return out


def end_jumps_mm_s(centres_mm: np.ndarray, fps: float, start: int, end: int) -> float:
    """The joint-velocity jump where a filled span ``[start, end)`` meets the known frames, mean of both ends [mm/s]:
    at frame ``start - 1`` (the velocity into the first filled frame against the one before) and at frame ``end``
    (the velocity out of the last filled frame against the one after)."""
    acc = accelerations_mm_s(centres_mm, fps)
    if not (2 <= start < end <= len(acc) - 2):
        raise ValueError(f"a span [{start}, {end}) needs two known frames either side in {len(acc)} frames")
    return float((acc[start - 1] + acc[end]) / 2)
