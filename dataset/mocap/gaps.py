"""Marker gaps: where each marker is missing, and filling them the way Vicon Nexus and Qualisys do.

Pure functions on arrays ``(n_frames, n_markers, 3)`` [mm] with NaN for missing
samples (see :func:`choreo.dataset.mocap.io.read_c3d` for how files encode gaps).

Filling (:func:`fill_gaps`), in this order:

1. **Spline fill** of gaps up to ``max_spline_gap_s``: a cubic spline through the
   marker's valid samples (scipy ``CubicSpline``), evaluated in the gap; gaps at
   the start or end of the take have no samples on one side and are not splined.
2. **Rigid-body fill** of longer gaps up to ``max_gap_s`` from markers of the same
   rigid cluster (segment) that are visible throughout the gap: at least three
   donors, as Nexus' "Rigid Body Fill" requires. The rotation from the donors'
   pose at the last frame before the gap (and at the first after it) to their
   pose in each gap frame is found with scipy ``Rotation.align_vectors`` (Kabsch)
   and applied to the marker's position at that reference frame; with references
   on both sides the two estimates are blended linearly across the gap, so the
   fill joins both ends without a jump.
3. Gaps longer than ``max_gap_s``, or without three donors, stay gaps and are
   reported with the reason.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class MarkerGaps:
    """Gaps of one marker over a take."""

    label: str
    n_missing_frames: int
    missing_share: float  # n_missing_frames / n_frames
    gaps: tuple[tuple[int, int], ...]  # half-open frame spans [start, end)

    @property
    def n_gaps(self) -> int:
        return len(self.gaps)

    @property
    def longest(self) -> tuple[int, int] | None:
        """The longest gap's span (the earliest of equal ones), or None."""
        return max(self.gaps, key=lambda g: (g[1] - g[0], -g[0])) if self.gaps else None

    @property
    def longest_gap_frames(self) -> int:
        g = self.longest
        return 0 if g is None else g[1] - g[0]


def missing_runs(missing: np.ndarray) -> list[tuple[int, int]]:
    """Half-open spans ``[start, end)`` of consecutive True values of a 1-D mask."""
    m = np.asarray(missing, dtype=bool)
    if m.ndim != 1:
        raise ValueError(f"mask must be one-dimensional, got shape {m.shape}")
    d = np.diff(np.concatenate(([0], m.view(np.int8), [0])))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [(int(s), int(e)) for s, e in zip(starts, ends)]


def gap_report(positions_mm: np.ndarray, labels: tuple[str, ...] | list[str]) -> list[MarkerGaps]:
    """Per marker: frames missing, share, and every gap. ``positions_mm`` is (n_frames, n_markers, 3)."""
    pos = np.asarray(positions_mm)
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[1] != len(labels):
        raise ValueError(f"positions must have shape (n_frames, {len(labels)}, 3), got {pos.shape}")
    missing = ~np.isfinite(pos).all(axis=2)  # (n_frames, n_markers)
    n = max(pos.shape[0], 1)
    return [
        MarkerGaps(lab, int(missing[:, i].sum()), float(missing[:, i].sum() / n), tuple(missing_runs(missing[:, i])))
        for i, lab in enumerate(labels)
    ]


@dataclass(frozen=True)
class FillSettings:
    """Gap-filling limits, in seconds so they mean the same at any frame rate."""

    max_spline_gap_s: float = 0.25  # Nexus' default spline-fill limit is 20 frames at 80-100 Hz
    max_gap_s: float = 2.0  # longer gaps are never invented: they stay and are reported

    def __post_init__(self) -> None:
        if not (0 <= self.max_spline_gap_s <= self.max_gap_s):
            raise ValueError(
                f"need 0 <= max_spline_gap_s <= max_gap_s, got {self.max_spline_gap_s} and {self.max_gap_s} s"
            )

    def signature(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    def frames(self, frame_rate_hz: float) -> tuple[int, int]:
        """(spline limit, overall limit) in whole frames at ``frame_rate_hz``."""
        return int(np.floor(self.max_spline_gap_s * frame_rate_hz + 1e-9)), int(
            np.floor(self.max_gap_s * frame_rate_hz + 1e-9)
        )


@dataclass(frozen=True)
class FilledGap:
    label: str
    start_frame: int
    end_frame: int  # exclusive
    method: str  # 'spline', 'rigid:<donor>,<donor>,...' or 'left: <reason>'

    @property
    def filled(self) -> bool:
        return not self.method.startswith("left")


@dataclass(frozen=True)
class FillResult:
    positions_mm: np.ndarray  # (n_frames, n_markers, 3) [mm], NaN where gaps were left
    gaps: tuple[FilledGap, ...]  # every gap of the input, with what was done

    @property
    def left(self) -> tuple[FilledGap, ...]:
        return tuple(g for g in self.gaps if not g.filled)

    def digest(self) -> str:
        return hashlib.sha256(np.ascontiguousarray(self.positions_mm).tobytes()).hexdigest()


def _rigid_fill(pos: np.ndarray, target: int, donors: list[int], s: int, e: int) -> np.ndarray | None:
    """Positions (e - s, 3) of marker ``target`` in frames [s, e) from the donors' rigid motion."""
    from scipy.spatial.transform import Rotation

    n = pos.shape[0]
    refs = [r for r in (s - 1, e) if 0 <= r < n and np.isfinite(pos[r, [target, *donors]]).all()]
    if not refs:
        return None
    estimates = []
    for r in refs:
        a0 = pos[r, donors]  # (k, 3) donors at the reference frame
        c0 = a0.mean(axis=0)
        est = np.empty((e - s, 3))
        for i, t in enumerate(range(s, e)):
            a = pos[t, donors]
            c = a.mean(axis=0)
            rot, _ = Rotation.align_vectors(a - c, a0 - c0)  # maps reference pose onto frame t
            est[i] = rot.apply(pos[r, target] - c0) + c
        estimates.append(est)
    if len(estimates) == 1:
        return estimates[0]
    w = ((np.arange(s, e) - (s - 1)) / (e - (s - 1)))[:, None]  # 0 at the frame before, 1 at the frame after
    return (1 - w) * estimates[0] + w * estimates[1]


def fill_gaps(
    positions_mm: np.ndarray,
    labels: tuple[str, ...] | list[str],
    frame_rate_hz: float,
    settings: FillSettings = FillSettings(),
    clusters: tuple[tuple[str, ...], ...] = (),
) -> FillResult:
    """Fill gaps by spline (short) and rigid body (longer, within ``clusters``); see module docstring.

    ``positions_mm`` (n_frames, n_markers, 3) [mm] is not modified. ``clusters`` are
    groups of labels that move as one rigid body (e.g. the four head markers).
    """
    from scipy.interpolate import CubicSpline

    if not frame_rate_hz > 0:
        raise ValueError(f"frame rate must be positive, got {frame_rate_hz} Hz")
    pos = np.array(positions_mm, dtype=np.float64, copy=True)
    n = pos.shape[0]
    spline_max, gap_max = settings.frames(frame_rate_hz)
    index = {lab: i for i, lab in enumerate(labels)}
    report = gap_report(pos, labels)
    outcome: dict[tuple[int, int, int], str] = {}

    # 1. spline: short interior gaps, from the marker's own valid samples.
    for i, mg in enumerate(report):
        short = [(s, e) for s, e in mg.gaps if e - s <= spline_max and s > 0 and e < n]
        valid = np.isfinite(pos[:, i]).all(axis=1)
        if not short or valid.sum() < 4:
            continue
        t = np.flatnonzero(valid)
        spline = CubicSpline(t, pos[t, i], axis=0)
        for s, e in short:
            pos[s:e, i] = spline(np.arange(s, e))
            outcome[(i, s, e)] = "spline"

    # 2. rigid body: longer gaps, from >= 3 markers of the same cluster visible throughout.
    cluster_of = {index[m]: [index[o] for o in c if o in index and o != m] for c in clusters for m in c if m in index}
    for i, mg in enumerate(report):
        for s, e in mg.gaps:
            if (i, s, e) in outcome:
                continue
            if e - s > gap_max:
                outcome[(i, s, e)] = (
                    f"left: {e - s} frames is longer than the {gap_max}-frame limit ({settings.max_gap_s:g} s)"
                )
                continue
            donors = [d for d in cluster_of.get(i, []) if np.isfinite(pos[s:e, d]).all()]
            filled = _rigid_fill(pos, i, donors, s, e) if len(donors) >= 3 else None
            if filled is None:
                why = (
                    "no three markers of its segment are visible throughout"
                    if len(donors) < 3
                    else "its segment has no frame with every marker visible next to the gap"
                )
                if e - s <= spline_max:
                    why = "it touches the start or end of the take and " + why
                outcome[(i, s, e)] = f"left: {why}"
                continue
            pos[s:e, i] = filled
            outcome[(i, s, e)] = "rigid:" + ",".join(labels[d] for d in donors)
    gaps = tuple(FilledGap(mg.label, s, e, outcome[(i, s, e)]) for i, mg in enumerate(report) for s, e in mg.gaps)
    return FillResult(pos, gaps)


def hold_nearest(values: np.ndarray, good: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Rows of ``values`` where ``good`` is False take the nearest good row (``fallback`` when none is good)."""
    if good.all():
        return values
    if not good.any():
        return np.broadcast_to(fallback, values.shape).copy()
    idx = np.flatnonzero(good)
    t = np.arange(values.shape[0])
    pos = np.searchsorted(idx, t).clip(0, idx.size - 1)
    left, right = idx[(pos - 1).clip(0)], idx[pos]
    return values[np.where(np.abs(t - left) <= np.abs(right - t), left, right)]
