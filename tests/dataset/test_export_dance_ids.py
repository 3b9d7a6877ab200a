"""The release export gives every dance its own dance_id, and its own copy of the music named by it."""

from __future__ import annotations

import json

from choreo.dataset.annotation import new_dance
from choreo.dataset.choreography import StepSpec
from choreo.dataset.demo import DEMO_TRACKS, beat_times_s
from choreo.dataset.recipes.choreonet import export_release


def test_two_dances_on_one_track_get_two_dance_ids_and_two_music_files(demo, tmp_path):
    w = DEMO_TRACKS[0]
    new_dance(demo, w.track_id, "Ana", beat_times_s(w), 0, (StepSpec("W-1-1", 3),))
    new_dance(demo, w.track_id, "Bo", beat_times_s(w), 2, (StepSpec("W-2-1", 3),))
    export_release(demo, tmp_path / "out")
    dances = json.loads((tmp_path / "out" / "choreography" / "W.json").read_text())
    ids = [d["dance_id"] for d in dances]
    assert len(dances) == 3 and len(set(ids)) == 3  # the demo's own dance, Ana's and Bo's
    music = sorted(p.stem for p in (tmp_path / "out" / "music" / "W").iterdir())
    assert music == sorted(str(i) for i in ids)
    sizes = {p.stat().st_size for p in (tmp_path / "out" / "music" / "W").iterdir()}
    assert len(sizes) == 1  # the same track's audio, once per dance
