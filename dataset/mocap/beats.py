"""Kinematic beats: moments of sudden limb deceleration, which dancers put on the musical beat.

Method (``speed-minima/1``), after the motion-beat analyses of Kim, Park and Shin
(2003), "Rhythmic-motion synthesis based on motion-beat analysis", ACM TOG 22(3),
and Shiratori, Nakazawa and Ikeuchi (2004), "Detecting dance motion structure
through music analysis", FG 2004: the speed of each end effector (both wrists,
both ankles) [mm/s] by central differences, summed over effectors, smoothed with a
Gaussian of ``sigma_s``; a kinematic beat is a local minimum of that curve that
the motion falls into by at least ``min_drop`` times the clip's median speed
(its prominence), at least ``min_interval_s`` after the previous one. A minimum
reached by a sharp fall is a sudden deceleration; the prominence threshold
drops the small wobbles of a held pose.

:func:`beat_hit_share` compares the detected beats with the clip's musical
beats, taken as ``n_beats`` evenly spaced beats from the clip's start (CAU clips
start on a beat): the share of musical beats with a kinematic beat within
``tolerance_s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

METHOD = "speed-minima/1"


@dataclass(frozen=True)
class BeatSettings:
    effectors: tuple[str, ...] = ("LWRA", "RWRA", "LANK", "RANK")
    sigma_s: float = 0.05  # Gaussian smoothing of the speed [s]
    min_interval_s: float = 0.25  # beats at most 240 per minute [s]
    min_drop: float = 0.2  # prominence, as a share of the clip's median speed
    tolerance_s: float = 0.1  # for beat_hit_share [s]

    def signature(self) -> str:
        return (
            f"{METHOD} effectors={','.join(self.effectors)} sigma_s={self.sigma_s:g} "
            f"min_interval_s={self.min_interval_s:g} "
            f"min_drop={self.min_drop:g} tolerance_s={self.tolerance_s:g}"
        )


@dataclass(frozen=True)
class KinematicBeats:
    frames: np.ndarray  # (n_beats,) fractional frames from the first frame given [frames]
    speed_mm_s: np.ndarray  # (n_beats,) smoothed summed speed at each beat [mm/s]
    drop_mm_s: np.ndarray  # (n_beats,) prominence of each minimum [mm/s]
    curve_mm_s: np.ndarray  # (n_frames,) the smoothed summed speed [mm/s]


def _interp_nans(x: np.ndarray) -> np.ndarray:
    """Linear interpolation over NaN runs of each column of (n, k); edges held."""
    out = x.copy()
    t = np.arange(x.shape[0])
    for c in range(x.shape[1]):
        ok = np.isfinite(x[:, c])
        if ok.any() and not ok.all():
            out[~ok, c] = np.interp(t[~ok], t[ok], x[ok, c])
    return out


def detect(effectors_mm: np.ndarray, frame_rate_hz: float, settings: BeatSettings = BeatSettings()) -> KinematicBeats:
    """Kinematic beats of end-effector trajectories ``(n_frames, n_effectors, 3)`` [mm].

    Effectors missing in every frame are ignored; NaN gaps are bridged linearly.
    Raises ``ValueError`` for a non-positive frame rate or no usable effector.
    """
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import find_peaks

    if not frame_rate_hz > 0:
        raise ValueError(f"frame rate must be positive, got {frame_rate_hz} Hz; did you pass frames instead of Hz?")
    p = np.asarray(effectors_mm, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"effector positions must have shape (n_frames, n_effectors, 3), got {p.shape}")
    usable = np.isfinite(p).all(axis=2).any(axis=0)
    empty = KinematicBeats(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(p.shape[0]))
    if not usable.any():
        raise ValueError("no end effector has any valid sample")
    if p.shape[0] < 3:
        return empty
    p = p[:, usable]
    flat = _interp_nans(p.reshape(p.shape[0], -1)).reshape(p.shape)
    speed = np.linalg.norm(np.gradient(flat, axis=0), axis=2) * frame_rate_hz  # (n_frames, n_effectors) [mm/s]
    curve = gaussian_filter1d(speed.sum(axis=1), settings.sigma_s * frame_rate_hz, mode="nearest")
    prom = settings.min_drop * float(np.median(curve))
    idx, props = find_peaks(
        -curve, distance=max(1, int(round(settings.min_interval_s * frame_rate_hz))), prominence=max(prom, 1e-9)
    )
    # Sub-frame position of each minimum by a parabola through it and its neighbours.
    frac = np.zeros(idx.size)
    inner = (idx > 0) & (idx < curve.size - 1)
    a, b, c = curve[idx[inner] - 1], curve[idx[inner]], curve[idx[inner] + 1]
    den = a - 2 * b + c
    frac[inner] = np.where(den > 0, 0.5 * (a - c) / np.where(den > 0, den, 1.0), 0.0)
    return KinematicBeats(idx + frac, curve[idx], props["prominences"], curve)


def beat_hit_share(beat_times_s: np.ndarray, n_beats: int, duration_s: float, tolerance_s: float) -> float:
    """Share of ``n_beats`` evenly spaced musical beats from 0 with a kinematic beat within ``tolerance_s``."""
    if n_beats < 1 or not duration_s > 0:
        raise ValueError(f"need n_beats >= 1 and a positive duration, got {n_beats} beats in {duration_s} s")
    musical = np.arange(n_beats) * (duration_s / n_beats)
    kb = np.asarray(beat_times_s, dtype=np.float64)
    if kb.size == 0:
        return 0.0
    nearest = np.min(np.abs(musical[:, None] - kb[None, :]), axis=1)
    return float(np.mean(nearest <= tolerance_s))
