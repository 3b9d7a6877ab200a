"""choreo features on a dance type the dataset declares: its beats per bar and tempo range drive the trackers."""

from __future__ import annotations

import pytest

from choreo.cli import EXIT_INPUT, main
from choreo.dataset.music.pipeline import load_grid, run_features, tempo_ranges
from choreo.dataset.records import DanceType
from choreo.dataset.store import DatasetError
from choreo.dataset.tracks import add_track


def waltz_audio(ds):
    t = ds.read("tracks").set_index("track_id")
    return ds.resolve(t.loc["demo-waltz", "path"])


@pytest.mark.slow
def test_declared_bar_and_tempo_range_are_used(demo):
    # The demo waltz is 90 bpm in 3/4. Declared as a type searched at 100-200 bpm, the tracker
    # can only land on the double tempo; its bars keep the declared 3 beats.
    demo.declare_dance_type(DanceType(code="vW", name="Fast waltz", beats_per_bar=3, min_bpm=100.0, max_bpm=200.0))
    add_track(demo, waltz_audio(demo), "vW", track_id="vW-1")
    r = tempo_ranges(demo)["vW"]
    assert (r.min_bpm, r.max_bpm, r.source) == (100.0, 200.0, "declared in the manifest")
    s = run_features(demo, ["vW-1"], workers=1)
    assert [x.track_id for x in s.results if x.ok] == ["vW-1"] and not s.failed
    _, grid = load_grid(demo, "vW-1", "detected")
    assert grid.tempo_bpm() == pytest.approx(180, rel=0.05)
    assert grid.beats_per_bar == 3 and set(grid.beat_in_bar) == {1, 2, 3}
    # the same audio as a release waltz: its own range, the real tempo
    s = run_features(demo, ["demo-waltz"], workers=1)
    assert load_grid(demo, "demo-waltz", "detected")[1].tempo_bpm() == pytest.approx(90, rel=0.02)


def test_overrides_of_declared_and_unknown_types(demo):
    demo.declare_dance_type(DanceType(code="vW", name="Fast waltz", beats_per_bar=3, min_bpm=100.0, max_bpm=200.0))
    r = tempo_ranges(demo, {"vW": (70.0, 110.0)})["vW"]
    assert (r.min_bpm, r.max_bpm, r.source) == (70.0, 110.0, "given")
    with pytest.raises(DatasetError, match=r"--tempo names unknown dance types \['gBR'\]"):
        tempo_ranges(demo, {"gBR": (70.0, 110.0)})
    with pytest.raises(DatasetError, match=r"--beats-per-bar names unknown dance types \['gBR'\]"):
        run_features(demo, workers=1, beats_per_bar={"gBR": 4})
    assert main(["features", str(demo.root), "--tempo", "gBR=80:120"]) == EXIT_INPUT


def test_a_track_of_an_undeclared_type_stops_the_run_with_how_to_declare(demo, capsys):
    with demo.transaction("a track typed by hand") as txn:
        t = txn.read("tracks")
        txn.write("tracks", t.assign(dance_type=t["dance_type"].where(t["track_id"] != "demo-waltz", "gBR")))
    assert main(["features", str(demo.root)]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert "track demo-waltz has dance type 'gBR', which the manifest does not declare" in err
    assert f"choreo dance-type add {demo.root} gBR" in err
    assert demo.read("features").empty
