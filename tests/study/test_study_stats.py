"""The study's statistics on hand-made rating tables whose figures are worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from choreo.baselines.study.stats import (
    COLUMNS,
    BootstrapSettings,
    krippendorff_alpha,
    means_and_differences,
    screen_raters,
)

# Krippendorff (2011), "Computing Krippendorff's Alpha-Reliability", the example with missing values: 4 coders, 12
# units, values 1-5; alpha ordinal 0.815 as printed there. Units are trials here: unit u is song u // 3, system
# SYSTEMS[u % 3].
NAN = None
CODERS = {
    "A": [1, 2, 3, 3, 2, 1, 4, 1, 2, NAN, NAN, NAN],
    "B": [1, 2, 3, 3, 2, 2, 4, 1, 2, 5, NAN, 3],
    "C": [NAN, 3, 3, 3, 2, 3, 4, 2, 2, 5, 1, NAN],
    "D": [1, 2, 3, 3, 2, 4, 4, 1, 2, 5, 1, NAN],
}
SYSTEMS = ["expert", "anchor", "model"]


def krippendorff_table(scale: str = "matchness") -> pd.DataFrame:
    rows = [
        (rater, f"t{u + 1:02d}", f"song{u // 3}", SYSTEMS[u % 3], scale, v)
        for rater, values in CODERS.items()
        for u, v in enumerate(values)
        if v is not None
    ]
    return pd.DataFrame(rows, columns=COLUMNS)


def test_alpha_ordinal_is_krippendorffs_published_value():
    assert krippendorff_alpha(krippendorff_table()) == {"matchness": pytest.approx(0.815, abs=5e-4)}


def test_means_by_hand():
    # expert: units 1, 4, 7, 10 -> (1+1+1) + (3*4) + (4*4) + (5*3) = 46 over 14 ratings; anchor: units 2, 5, 8, 11 ->
    # 9 + 8 + 5 + 2 = 24 over 14; model: units 3, 6, 9, 12 -> 12 + 10 + 8 + 3 = 33 over 13
    means, diffs = means_and_differences(krippendorff_table(), BootstrapSettings(n_resamples=200))
    got = {m.system: (m.mean, m.n_ratings, m.n_raters, m.n_songs) for m in means}
    assert got == {
        "expert": (pytest.approx(46 / 14), 14, 4, 4),
        "anchor": (pytest.approx(24 / 14), 14, 4, 4),
        "model": (pytest.approx(33 / 13), 13, 4, 4),
    }
    for m in means:
        assert m.lo <= m.mean <= m.hi
    d = {(x.system_a, x.system_b): x.diff for x in diffs}
    assert d[("anchor", "expert")] == pytest.approx(24 / 14 - 46 / 14)
    assert d[("expert", "model")] == pytest.approx(46 / 14 - 33 / 13)


def test_screening_by_hand():
    # song0: the reference (unit 1) is 1 for A, B and D, the anchor (unit 2) is 2: reversed. Pairs with both rated:
    # A songs 0-2 (1 of 3), B songs 0-2 (1 of 3), C songs 1-3 (0 of 3), D songs 0-3 (1 of 4); over 15 %: A, B, D
    flags = {
        f.rater: (f.n_pairs, f.n_reversed, f.flagged) for f in screen_raters(krippendorff_table(), "expert", "anchor")
    }
    assert flags == {"A": (3, 1, True), "B": (3, 1, True), "C": (3, 0, False), "D": (4, 1, True)}


def test_song_bootstrap_by_hand():
    # one rater, two songs scored 1 and 3: a replicate draws the songs (1,1), (1,3), (3,1) or (3,3), so its mean is
    # 1, 2 or 3 with chances 1/4, 1/2, 1/4: the 95 % interval is 1 to 3. System b scores 1 lower on both songs, so
    # every replicate's difference is 1.
    t = pd.DataFrame(
        [
            ("r", "t1", "s1", "a", "naturalness", 1),
            ("r", "t2", "s2", "a", "naturalness", 3),
            ("r", "t3", "s1", "b", "naturalness", 0),
            ("r", "t4", "s2", "b", "naturalness", 2),
        ],
        columns=COLUMNS,
    )
    means, diffs = means_and_differences(t, BootstrapSettings(n_resamples=4000, seed=1))
    a = next(m for m in means if m.system == "a")
    assert (a.mean, a.lo, a.hi) == (2.0, 1.0, 3.0)
    assert [(x.diff, x.lo, x.hi) for x in diffs] == [(1.0, 1.0, 1.0)]


def test_without_resampling_the_interval_is_the_mean():
    means, _ = means_and_differences(krippendorff_table(), BootstrapSettings(n_resamples=10, resampled=()))
    assert all(m.lo == pytest.approx(m.mean) == pytest.approx(m.hi) for m in means)


def test_seeded_and_reported():
    s = BootstrapSettings(n_resamples=300, seed=7)
    assert means_and_differences(krippendorff_table(), s) == means_and_differences(krippendorff_table(), s)
    assert s.signature() == "percentile bootstrap, 300 resamples of raters and songs, seed 7, 95% intervals"


def test_alpha_needs_two_raters():
    t = krippendorff_table()
    assert math.isnan(krippendorff_alpha(t[t["rater"] == "A"])["matchness"])


@pytest.mark.parametrize(
    "change, match",
    [
        ({"score": 6}, "outside 0-5"),
        ({"score": -1}, "outside 0-5"),
    ],
)
def test_bad_tables(change, match):
    t = krippendorff_table()
    t.loc[0, list(change)] = list(change.values())
    with pytest.raises(ValueError, match=match):
        means_and_differences(t)


def test_duplicate_rating_refused():
    t = krippendorff_table()
    with pytest.raises(ValueError, match="twice"):
        krippendorff_alpha(pd.concat([t, t.iloc[:1]]))


@pytest.mark.parametrize("settings, match", [({"n_resamples": 0}, "at least 1"), ({"level": 95}, "share")])
def test_bad_settings(settings, match):
    with pytest.raises(ValueError, match=match):
        BootstrapSettings(**settings)


def test_replicate_weights_are_counts():
    from choreo.baselines.study.stats import _replicate_weights

    w = _replicate_weights(5, BootstrapSettings(n_resamples=50), np.random.default_rng(0), True)
    assert w.shape == (50, 5) and (w.sum(axis=1) == 5).all()
