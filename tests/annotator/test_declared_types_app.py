"""AppTest: a dance type the dataset declares is offered on Tracks and named on Annotate."""

from __future__ import annotations

import sys
from pathlib import Path

from streamlit.testing.v1 import AppTest

from choreo.dataset.records import DanceType
from choreo.dataset.tracks import add_track

APP = str(Path(__file__).resolve().parents[2] / "annotator" / "app.py")


def open_app(ds_root: Path, monkeypatch) -> AppTest:
    monkeypatch.setattr(sys, "argv", ["app.py", str(ds_root)])
    at = AppTest.from_file(APP, default_timeout=60)
    at.run()
    return at


def test_declared_type_on_tracks_and_annotate(demo, monkeypatch):
    demo.declare_dance_type(DanceType(code="gBR", name="Break", beats_per_bar=4, min_bpm=80.0, max_bpm=130.0))
    audio = demo.resolve(demo.read("tracks").set_index("track_id").loc["demo-waltz", "path"])
    add_track(demo, audio, "gBR", track_id="gBR-1")
    at = open_app(demo.root, monkeypatch)
    assert not at.exception, [e.message for e in at.exception]
    (box,) = [s for s in at.selectbox if s.label == "Dance type"]
    assert box.options == ["C (Cha-cha)", "R (Rumba)", "T (Tango)", "W (Waltz)", "gBR (Break)"]
    assert "gBR-1" in set(at.dataframe[0].value["track"])

    at.switch_page("screens/annotate.py").run()
    at.sidebar.text_input(key="annotator").input("Ana").run()
    at.selectbox(key="track").select("gBR-1").run()
    at.selectbox(key="dance").select("+ new dance").run()
    assert not at.exception, [e.message for e in at.exception]
    assert "New Break dance on gBR-1" in [h.value for h in at.subheader]
