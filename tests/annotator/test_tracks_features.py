"""The Tracks page asks for features in the background: the run that asks returns with a progress bar, the page works
meanwhile, and when the request ends the page shows its outcome."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest

APP = str(Path(__file__).resolve().parents[2] / "annotator" / "app.py")

pytestmark = pytest.mark.slow  # a real extraction of the demo's two tracks


def test_extracting_runs_in_the_background_with_progress(demo, monkeypatch):
    from choreo.annotator.uploads import feature_queue
    from choreo.dataset.music.pipeline import tracks_without_features

    monkeypatch.setattr(sys, "argv", ["app.py", str(demo.root)])
    at = AppTest.from_file(APP, default_timeout=60)
    at.run()
    assert not at.exception and tracks_without_features(demo) == ["demo-chacha", "demo-waltz"]
    t0 = time.monotonic()
    at.button(key="extract_missing").click().run()
    asked_s = time.monotonic() - t0
    assert not at.exception, [e.message for e in at.exception]
    queue = feature_queue(demo)
    assert queue.busy, f"the request ended within the page's run ({asked_s:.1f} s): it did not run in the background"
    (bar,) = at.get("progress")
    assert bar.proto.text.startswith("features of demo-")
    assert not [b for b in at.button if b.key == "extract_missing"]  # no second request for the same tracks
    at.switch_page("screens/library.py").run()  # the app goes on meanwhile
    assert not at.exception
    assert queue.wait(120)
    at.switch_page("screens/tracks.py").run()
    assert not at.exception
    assert any("features of demo-chacha, demo-waltz: done" in s.value for s in at.success)
    assert tracks_without_features(demo) == []
