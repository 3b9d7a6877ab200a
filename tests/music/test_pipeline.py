"""Feature runs over a dataset: cache, settings change, resume, bad tracks; grids and alignment findings."""

from __future__ import annotations

import numpy as np
import pytest

from choreo.cli import main
from choreo.dataset.demo import DEMO_TRACKS, beat_times_s, click_track
from choreo.dataset.music import grid as g
from choreo.dataset.music.pipeline import load_activations, load_grid, run_features, save_corrected_grid, tempo_ranges
from choreo.dataset.store import DatasetError
from choreo.dataset.tracks import add_track
from choreo.dataset.validate import validate

pytestmark = pytest.mark.slow  # training, clusters, servers or pipelines: minutes in all


def test_features_on_demo_then_cached(demo):
    s = run_features(demo, workers=1)
    assert [r.track_id for r in s.results if r.ok] == ["demo-waltz", "demo-chacha"] and not s.failed
    for t in DEMO_TRACKS:
        which, grid = load_grid(demo, t.track_id, "detected")
        truth = beat_times_s(t)
        assert len(grid) == len(truth)
        assert np.abs(grid.times_s - truth).max() < 0.020
        assert grid.beats_per_bar == t.beats_per_bar and (grid.beat_in_bar[:: t.beats_per_bar] == 1).all()
    act = load_activations(demo, "demo-waltz")
    assert act.beat.shape[0] == pytest.approx(40 * 100, abs=2) and act.chroma.shape == (pytest.approx(400, abs=2), 12)
    again = run_features(demo, workers=1)
    assert again.results == [] and sorted(again.cached) == ["demo-chacha", "demo-waltz"]


def test_changed_tempo_re_tracks_without_recomputing(demo):
    run_features(demo, workers=1)
    s = run_features(demo, workers=1, tempo={"W": (100.0, 200.0)})
    (r,) = s.results
    assert r.track_id == "demo-waltz" and r.ok and not r.computed_activations
    # forced above the real 90 bpm, the tracker lands on the double tempo
    _, grid = load_grid(demo, "demo-waltz", "detected")
    assert grid.tempo_bpm() == pytest.approx(180, rel=0.05)
    # back to the default range: cached, and the stored grid follows the cache
    s = run_features(demo, workers=1)
    assert s.results == [] and load_grid(demo, "demo-waltz", "detected")[1].tempo_bpm() == pytest.approx(90, rel=0.02)


def test_resume_after_interruption(demo):
    class Stop(Exception):
        pass

    def stop(_res):
        raise Stop

    with pytest.raises(Stop):
        run_features(demo, workers=1, on_result=stop)  # killed after the first track was committed
    s = run_features(demo, workers=1)
    assert len(s.cached) == 1 and len(s.results) == 1


def test_bad_tracks_are_reported_and_others_go_on(demo, write_audio):
    ok, _ = click_track(duration_s=8.0)
    short = add_track(demo, write_audio("short.wav", ok, 22050), "C")  # < 10 s: a warning
    silent = add_track(demo, write_audio("silence.wav", np.zeros(22050 * 12, dtype=np.float32), 22050), "C")
    s = run_features(demo, workers=2)
    by = {r.track_id: r for r in s.results}
    assert by[silent.track_id].ok is False and "no beats detected" in by[silent.track_id].error
    assert by[short.track_id].ok and "shorter than the 10 s" in by[short.track_id].warnings[0]
    assert by["demo-waltz"].ok and by["demo-chacha"].ok
    codes = {(f.code, f.key) for f in validate(demo, check_files=False).findings}
    assert ("file.audio_short", short.track_id) in codes


@pytest.mark.parametrize(
    "name, data, match",
    [
        ("empty.mp3", b"", "empty.mp3: empty file, not audio"),
        ("text.mp3", b"ID3 this is not audio" * 50, "not a readable audio file"),
        ("noise.wav", b"RIFF\x00\x00\x00\x00WAVEjunk", "not a readable audio file"),
    ],
)
def test_add_track_checks_content_not_extension(demo, tmp_path, name, data, match):
    p = tmp_path / name
    p.write_bytes(data)
    before = demo.manifest().revision
    with pytest.raises(DatasetError, match=match):
        add_track(demo, p, "W")
    assert demo.manifest().revision == before


def test_add_track_refuses_unknown_type_and_suffix(demo, tmp_path):
    with pytest.raises(DatasetError, match="unknown dance type"):
        add_track(demo, tmp_path / "a.wav", "X")
    with pytest.raises(DatasetError, match="unsupported file type"):
        add_track(demo, tmp_path / "a.txt", "W")


def test_tempo_ranges_follow_the_annotations(release_ds):
    r = tempo_ranges(release_ds)
    assert r["W"].min_bpm == pytest.approx(61.0, abs=1) and r["W"].max_bpm == pytest.approx(113.2, abs=1)
    assert "32 dances" in r["W"].source
    assert tempo_ranges(release_ds, {"W": (80.0, 100.0)})["W"].source == "given"


def test_corrected_grid_is_kept_beside_detected(demo):
    run_features(demo, workers=1, track_ids=["demo-chacha"])
    _, det = load_grid(demo, "demo-chacha", "detected")
    save_corrected_grid(demo, "demo-chacha", g.double(det))
    assert load_grid(demo, "demo-chacha")[0] == "corrected"
    assert load_grid(demo, "demo-chacha", "detected")[1].equals(det)
    save_corrected_grid(demo, "demo-chacha", None)
    assert load_grid(demo, "demo-chacha")[0] == "detected"


def test_cli_grid_and_features(demo, tmp_path, capsys):
    assert main(["features", str(demo.root), "--tracks", "demo-waltz", "--workers", "1"]) == 0
    assert main(["grid", str(demo.root), "demo-waltz", "double"]) == 0
    assert main(["grid", str(demo.root), "demo-waltz", "delete", "500"]) == 2
    assert "outside the grid" in capsys.readouterr().err
    assert main(["grid", str(demo.root), "demo-waltz", "shift-bars"]) == 2
    revision = demo.manifest().revision
    assert main(["grid", str(demo.root), "demo-waltz", "insert", "99999"]) == 2  # the demo's audio is 40 s
    assert "is at 99999.00 s, after the audio ends (40.00 s); 1 beat past the end, nothing saved" in (
        capsys.readouterr().err
    )
    late = tmp_path / "late.txt"
    late.write_text("1\t1\t1\n2\t2\t2\n1e9\t1e9\t3\n")  # an Audacity label file
    assert main(["import-beats", str(demo.root), "demo-waltz", str(late)]) == 2
    assert "after the audio ends" in capsys.readouterr().err and demo.manifest().revision == revision
    assert main(["features", str(demo.root), "--tempo", "W=100"]) == 2
    assert main(["plot", str(demo.root), "demo-waltz", "--dance", "DEMO_W_1", "-o", str(tmp_path / "f.html")]) == 0
    assert (tmp_path / "f.html").stat().st_size > 100_000


REAL_TRACKS = ["T-5", "W-15"]


@pytest.fixture(scope="module")
def real_features(release_grids):
    """The release with its features (the session's release_grids; built there once for every test that needs it)."""
    return release_grids


@pytest.mark.realdata
def test_real_tracks_features(real_features):
    ds = real_features
    assert all(load_grid(ds, t, "detected")[1] is not None for t in REAL_TRACKS)
    _, grid = load_grid(ds, "W-15", "detected")
    assert 80 < grid.tempo_bpm() < 95 and grid.beats_per_bar == 3


@pytest.mark.realdata
def test_real_alignment_findings(real_features):
    """Pinned: what placing DANCE_T_5 and DANCE_W_15 on their detected grids finds."""
    ds = real_features
    found = {
        (f.code, f.key): f
        for f in validate(ds, check_files=False).findings
        if f.code.startswith(("align.", "time.grid")) and f.key in ("DANCE_T_5", "DANCE_W_15")
    }
    assert set(found) == {
        ("time.grid_budget", "DANCE_T_5"),
        ("align.beyond_grid", "DANCE_T_5"),
        ("align.start_off_grid", "DANCE_T_5"),
        ("align.start_offset", "DANCE_W_15"),
    }
    # DANCE_W_15 starts at 0.0 s, 0.8 beats before the first beat, and its 84 beats fit the grid from there: information
    assert (
        found[("align.start_offset", "DANCE_W_15")].severity == "info"
        and "0.79 beats" in found[("align.start_offset", "DANCE_W_15")].message
    )
    assert found[("align.start_off_grid", "DANCE_T_5")].severity == "warning"
    assert "tempo octave suspected" in found[("time.grid_budget", "DANCE_T_5")].message
    assert "480 beats" in found[("align.beyond_grid", "DANCE_T_5")].message


def test_tracks_committed_in_batches_equal_one_commit_per_track(demo, tmp_path):
    """--commit-batch: the same rows and grids in fewer commits; an interrupted run commits what it computed."""
    import shutil

    from choreo.dataset.store import Dataset

    one = Dataset.open(shutil.copytree(demo.root, tmp_path / "one"))
    r0 = int(one.manifest().revision)
    run_features(one, workers=1)
    r_one = int(one.manifest().revision) - r0
    r0 = int(demo.manifest().revision)
    s = run_features(demo, workers=1, commit_batch=8)
    assert not s.failed and len(s.results) == 2
    assert (r_one, int(demo.manifest().revision) - r0) == (2, 1)
    for t in DEMO_TRACKS:
        a, b = load_grid(one, t.track_id, "detected")[1], load_grid(demo, t.track_id, "detected")[1]
        assert np.array_equal(a.times_s, b.times_s) and np.array_equal(a.beat_in_bar, b.beat_in_bar)
    cols = ["audio_sha256", "kind", "settings_key", "path", "n_rows"]
    fa, fb = (
        x.read_tables(["features"])["features"][cols].sort_values(cols).reset_index(drop=True) for x in (one, demo)
    )
    assert fa.equals(fb)

    class Stop(Exception):
        pass

    def stop(_res):
        raise Stop

    fresh = Dataset.open(shutil.copytree(tmp_path / "one", tmp_path / "fresh"))
    fresh_tables = fresh.read_tables(["features", "beats"])
    with fresh.transaction("forget the features") as txn:
        txn.write("features", fresh_tables["features"].iloc[0:0])
        txn.write("beats", fresh_tables["beats"][fresh_tables["beats"]["grid"] != "detected"])
    with pytest.raises(Stop):
        run_features(
            fresh, workers=1, commit_batch=8, on_result=stop
        )  # stopped after the first track, still waiting for its batch
    assert len(run_features(fresh, workers=1).cached) == 1  # what was computed was committed on the way out
    with pytest.raises(DatasetError, match="at least 1"):
        run_features(demo, workers=1, commit_batch=0)
    assert main(["features", str(demo.root), "--commit-batch", "0"]) == 2
