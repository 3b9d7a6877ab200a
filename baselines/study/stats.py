"""The statistics of a study's ratings (pure: a table in, numbers with their settings out).

The input is one row per rating with columns ``rater``, ``trial``, ``song``, ``system``,
``scale``, ``score`` (:func:`rating_table` builds it from a study and its ratings).

- **Means with intervals**: per system and scale the mean of every rating; its 95 % interval is
  a percentile bootstrap that resamples raters and songs with replacement (a two-way cluster
  bootstrap: a rater's ratings and a song's ratings are not independent of each other), each
  replicate's mean weighting a rating by how often its rater and its song were drawn.
- **Paired differences**: system minus system per scale, on the same replicates, so the
  interval of a difference keeps what the two systems share (the same raters, the same songs).
- **Agreement**: Krippendorff's alpha, ordinal, per scale, over the units (trials) and raters
  (the ``krippendorff`` package; missing ratings allowed).
- **Screening**: as MUSHRA's post-screening (ITU-R BS.1534-3, 4.1.2): a rater is flagged who
  scores the hidden reference below the low anchor in more than :data:`SCREEN_SHARE` of the
  song-and-scale pairs they rated both on.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from itertools import combinations

import numpy as np
import pandas as pd

from choreo.baselines.study.design import SCALE_NAMES, SCORE_MAX, SCORE_MIN, Rating, Study

SCREEN_SHARE = 0.15  # MUSHRA's rule: the reference below 90 in more than 15 % of the items
COLUMNS = ["rater", "trial", "song", "system", "scale", "score"]


@dataclass(frozen=True)
class BootstrapSettings:
    n_resamples: int = 2000
    seed: int = 0
    level: float = 0.95
    resampled: tuple[str, ...] = ("raters", "songs")

    def __post_init__(self) -> None:
        if self.n_resamples < 1:
            raise ValueError(f"n_resamples must be at least 1, got {self.n_resamples}")
        if not 0 < self.level < 1:
            raise ValueError(f"level is a share between 0 and 1 (0.95 for 95 %), got {self.level}")
        unknown = set(self.resampled) - {"raters", "songs"}
        if unknown:
            raise ValueError(f"resampled: {sorted(unknown)} are not raters or songs")

    def signature(self) -> str:
        what = " and ".join(self.resampled) or "nothing"
        return (
            f"percentile bootstrap, {self.n_resamples} resamples of {what}, seed {self.seed}, "
            f"{self.level:.0%} intervals"
        )


@dataclass(frozen=True)
class MeanCI:
    system: str
    scale: str
    mean: float
    lo: float
    hi: float
    n_ratings: int
    n_raters: int
    n_songs: int


@dataclass(frozen=True)
class Difference:
    scale: str
    system_a: str
    system_b: str
    diff: float  # mean of a minus mean of b
    lo: float
    hi: float


@dataclass(frozen=True)
class RaterFlag:
    rater: str
    n_pairs: int  # song-and-scale pairs with both the reference and the anchor rated
    n_reversed: int  # of them, the reference below the anchor
    flagged: bool


def rating_table(study: Study, ratings: list[Rating]) -> pd.DataFrame:
    """One row per rating with its trial's song and system (see the module docstring)."""
    by_trial = {t.trial: t for t in study.trials}
    rows = [
        (r.rater, r.trial, by_trial[r.trial].song, by_trial[r.trial].system, r.scale, int(r.score)) for r in ratings
    ]
    return pd.DataFrame(rows, columns=COLUMNS).astype({"score": "int64"})


def check_table(table: pd.DataFrame) -> None:
    """Raise ValueError naming the first problem of a rating table (missing columns, scores out of range)."""
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"the rating table has no column {missing}; it needs {COLUMNS}")
    bad = table[(table["score"] < SCORE_MIN) | (table["score"] > SCORE_MAX)]
    if len(bad):
        r = bad.iloc[0]
        raise ValueError(
            f"rater {r.rater}, trial {r.trial}, {r.scale}: score {r.score} is outside {SCORE_MIN}-{SCORE_MAX}"
        )
    dup = table.duplicated(["rater", "trial", "scale"])
    if dup.any():
        r = table[dup].iloc[0]
        raise ValueError(f"rater {r.rater} rated trial {r.trial} on {r.scale} twice")


def _replicate_weights(n: int, settings: BootstrapSettings, rng: np.random.Generator, resample: bool) -> np.ndarray:
    """(n_resamples, n) how often each cluster is drawn in each replicate (all ones when not resampled)."""
    if not resample:
        return np.ones((settings.n_resamples, n))
    draws = rng.integers(0, n, size=(settings.n_resamples, n))
    return np.stack([np.bincount(d, minlength=n) for d in draws]).astype(np.float64)


def _replicates(table: pd.DataFrame, systems: list[str], settings: BootstrapSettings):
    """Per scale: (point means (n_systems,), replicate means (n_resamples, n_systems)); NaN where unrated."""
    raters = sorted(table["rater"].unique())
    songs = sorted(table["song"].unique())
    rng = np.random.default_rng(settings.seed)
    w = _replicate_weights(len(raters), settings, rng, "raters" in settings.resampled)  # (B, R)
    v = _replicate_weights(len(songs), settings, rng, "songs" in settings.resampled)  # (B, S)
    ri = {r: i for i, r in enumerate(raters)}
    si = {s: i for i, s in enumerate(songs)}
    ki = {k: i for i, k in enumerate(systems)}
    out = {}
    for scale, g in table.groupby("scale"):
        total = np.zeros((len(systems), len(raters), len(songs)))  # (K, R, S) sum of scores
        count = np.zeros_like(total)  # (K, R, S) ratings
        idx = (g["system"].map(ki).to_numpy(), g["rater"].map(ri).to_numpy(), g["song"].map(si).to_numpy())
        np.add.at(total, idx, g["score"].to_numpy(dtype=np.float64))
        np.add.at(count, idx, 1.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            point = total.sum(axis=(1, 2)) / count.sum(axis=(1, 2))
            num = np.einsum("br,krs,bs->bk", w, total, v)
            den = np.einsum("br,krs,bs->bk", w, count, v)
            reps = num / den  # (B, K)
        out[str(scale)] = (point, reps)
    return out


def _interval(x: np.ndarray, level: float) -> tuple[float, float]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    a = (1 - level) / 2 * 100
    lo, hi = np.percentile(x, [a, 100 - a])
    return float(lo), float(hi)


def means_and_differences(
    table: pd.DataFrame, settings: BootstrapSettings = BootstrapSettings(), systems: list[str] | None = None
) -> tuple[list[MeanCI], list[Difference]]:
    """Per system and scale the mean with its bootstrap interval; per scale and pair of systems the difference."""
    check_table(table)
    if table.empty:
        return [], []
    systems = systems or sorted(table["system"].unique())
    reps = _replicates(table, systems, settings)
    means, diffs = [], []
    for scale in [s for s in SCALE_NAMES if s in reps] + sorted(set(reps) - set(SCALE_NAMES)):
        point, r = reps[scale]
        g = table[table["scale"] == scale]
        for k, system in enumerate(systems):
            h = g[g["system"] == system]
            if h.empty:
                continue
            lo, hi = _interval(r[:, k], settings.level)
            means.append(
                MeanCI(system, scale, float(point[k]), lo, hi, len(h), h["rater"].nunique(), h["song"].nunique())
            )
        for a, b in combinations(range(len(systems)), 2):
            if not (np.isfinite(point[a]) and np.isfinite(point[b])):
                continue
            lo, hi = _interval(r[:, a] - r[:, b], settings.level)
            diffs.append(Difference(scale, systems[a], systems[b], float(point[a] - point[b]), lo, hi))
    return means, diffs


def krippendorff_alpha(table: pd.DataFrame) -> dict[str, float]:
    """Per scale Krippendorff's alpha, ordinal, with trials as units and raters as coders (NaN: too few pairs)."""
    import krippendorff

    check_table(table)
    out: dict[str, float] = {}
    for scale in [s for s in SCALE_NAMES if s in set(table["scale"])]:
        g = table[table["scale"] == scale]
        data = g.pivot(index="rater", columns="trial", values="score").to_numpy(dtype=np.float64)  # (raters, units)
        pairable = (np.isfinite(data).sum(axis=0) >= 2).sum()
        if data.shape[0] < 2 or pairable == 0 or len(np.unique(data[np.isfinite(data)])) < 2:
            out[scale] = float("nan")
            continue
        out[scale] = float(
            krippendorff.alpha(
                reliability_data=data,
                level_of_measurement="ordinal",
                value_domain=np.arange(SCORE_MIN, SCORE_MAX + 1),
            )
        )
    return out


def screen_raters(table: pd.DataFrame, reference: str, anchor: str | None, share: float = SCREEN_SHARE):
    """Per rater how often they scored the reference below the anchor (see the module docstring)."""
    check_table(table)
    if anchor is None:
        return []
    out = []
    for rater, g in table.groupby("rater"):
        ref = g[g["system"] == reference].set_index(["song", "scale"])["score"]
        anc = g[g["system"] == anchor].set_index(["song", "scale"])["score"]
        both = ref.index.intersection(anc.index)
        n_rev = int((ref.loc[both] < anc.loc[both]).sum())
        out.append(RaterFlag(str(rater), len(both), n_rev, bool(len(both)) and n_rev / len(both) > share))
    return out


def as_dicts(items) -> list[dict]:
    return [asdict(x) for x in items]
