"""Gap runs, the per-marker report, spline and rigid-body filling, the max-gap limit."""

from __future__ import annotations

import mocap_synth as synth
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from choreo.dataset.mocap import skeleton as sk
from choreo.dataset.mocap.gaps import FillSettings, fill_gaps, gap_report, missing_runs


@given(st.lists(st.booleans(), max_size=60))
def test_missing_runs_cover_exactly_the_missing_frames(mask):
    runs = missing_runs(np.array(mask, dtype=bool))
    rebuilt = np.zeros(len(mask), bool)
    for s, e in runs:
        assert e > s
        rebuilt[s:e] = True
    assert rebuilt.tolist() == list(mask)
    assert all(a[1] < b[0] for a, b in zip(runs, runs[1:]))  # separate, ordered


def test_gap_report_share_longest_and_where():
    pos = np.ones((100, 2, 3))
    pos[10:13, 0] = np.nan
    pos[50:60, 0] = np.nan
    (a, b) = gap_report(pos, ["A", "B"])
    assert (a.n_missing_frames, a.n_gaps, a.longest, a.longest_gap_frames) == (13, 2, (50, 60), 10)
    assert a.missing_share == pytest.approx(0.13)
    assert b.n_gaps == 0 and b.longest is None


def smooth_take(n=400):
    markers, _ = synth.markers(synth.random_rotations(n, seed=11))
    return markers


def test_spline_fills_short_gaps_closely():
    truth = smooth_take()
    k = sk.PLUG_IN_GAIT_ROLES.index("LKNE")
    holed = truth.copy()
    holed[100:110, k] = np.nan
    res = fill_gaps(holed, sk.PLUG_IN_GAIT_ROLES, 80.0, FillSettings(), sk.RIGID_CLUSTERS)
    assert [g.method for g in res.gaps] == ["spline"]
    assert np.abs(res.positions_mm[100:110, k] - truth[100:110, k]).max() < 2.0  # [mm]
    assert np.isnan(holed[100:110, k]).all()  # the input is not modified


def test_rigid_body_fills_long_gaps_from_its_segment():
    truth = smooth_take()
    k = sk.PLUG_IN_GAIT_ROLES.index("LFHD")
    holed = truth.copy()
    holed[100:180, k] = np.nan  # 1 s: too long for the spline
    res = fill_gaps(holed, sk.PLUG_IN_GAIT_ROLES, 80.0, FillSettings(), sk.RIGID_CLUSTERS)
    assert res.gaps[0].method == "rigid:RFHD,LBHD,RBHD"
    assert np.abs(res.positions_mm[100:180, k] - truth[100:180, k]).max() < 1e-6  # a truly rigid head


def test_gaps_beyond_the_limit_stay_and_say_why():
    truth = smooth_take()
    head, knee = sk.PLUG_IN_GAIT_ROLES.index("LFHD"), sk.PLUG_IN_GAIT_ROLES.index("LKNE")
    holed = truth.copy()
    holed[50:250, head] = np.nan  # 2.5 s > max_gap_s
    holed[300:340, knee] = np.nan  # 0.5 s, and the thigh has no three rigid donors
    res = fill_gaps(
        holed, sk.PLUG_IN_GAIT_ROLES, 80.0, FillSettings(max_spline_gap_s=0.25, max_gap_s=2.0), sk.RIGID_CLUSTERS
    )
    why = {g.label: g.method for g in res.left}
    assert "longer than the 160-frame limit" in why["LFHD"]
    assert "no three markers of its segment" in why["LKNE"]
    assert np.isnan(res.positions_mm[50:250, head]).all()


def test_fill_settings_are_checked():
    with pytest.raises(ValueError, match="max_spline_gap_s <= max_gap_s"):
        FillSettings(max_spline_gap_s=3.0, max_gap_s=1.0)
