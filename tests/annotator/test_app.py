"""AppTest smoke tests: every page renders on the demo and on the real release."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest

APP = str(Path(__file__).resolve().parents[2] / "annotator" / "app.py")


def open_app(ds_root: Path, monkeypatch) -> AppTest:
    monkeypatch.setattr(sys, "argv", ["app.py", str(ds_root)])
    at = AppTest.from_file(APP, default_timeout=60)
    return at.run()


@pytest.mark.parametrize("page", ["pages/tracks.py", "pages/dance.py", "pages/validate.py"])
def test_pages_render_on_demo(demo, monkeypatch, page):
    at = open_app(demo.root, monkeypatch)
    at.switch_page(page).run()
    assert not at.exception


def test_tracks_page_lists_the_demo_tracks(demo, monkeypatch):
    at = open_app(demo.root, monkeypatch)
    df = at.dataframe[0].value
    assert sorted(df["track"]) == ["demo-chacha", "demo-waltz"]


@pytest.mark.realdata
def test_real_release_tracks_and_dance(release_ds, monkeypatch):
    at = open_app(release_ds.root, monkeypatch)
    assert not at.exception
    assert len(at.dataframe[0].value) == 57
    at.switch_page("pages/dance.py").run()
    at.selectbox(key="dance").select("DANCE_T_7").run()
    assert not at.exception
    assert any("time.beyond_audio" in str(v) for v in at.dataframe[1].value["code"])
