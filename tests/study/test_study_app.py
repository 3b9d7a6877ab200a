"""AppTest of the rating page: consent, a rated trial stored at once, the same name resuming, systems hidden."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest

from choreo.baselines.study.io import read_ratings, read_sessions, read_study

PAGE = Path(__file__).resolve().parents[2] / "annotator" / "screens" / "study.py"
pytestmark = pytest.mark.slow  # the tiny study renders six videos first


def open_page(folder: Path, monkeypatch) -> AppTest:
    monkeypatch.setattr(sys, "argv", ["study.py", str(folder)])
    at = AppTest.from_file(str(PAGE), default_timeout=60)
    at.run()
    return at


def sign_in(at: AppTest, name: str, consent: bool = True) -> None:
    at.text_input[0].input(name)
    if consent:
        at.checkbox[0].check()
    at.button[0].click()
    at.run()


def shown(at: AppTest) -> str:
    return at.caption[0].value.rsplit("·", 1)[1].strip()


def test_consent_rate_resume(tiny_study, monkeypatch):
    at = open_page(tiny_study, monkeypatch)
    sign_in(at, "ann", consent=False)
    assert "Tick the box" in at.error[0].value and not read_sessions(tiny_study, read_study(tiny_study))
    sign_in(at, "ann")
    study = read_study(tiny_study)
    order = read_sessions(tiny_study, study)["ann"].order
    assert shown(at) == order[0]
    page_text = " ".join(m.value for m in at.markdown) + " ".join(h.value for h in at.header)
    assert not {"expert", "ngram", "anchor"} & set(page_text.lower().split())
    assert [r.label for r in at.radio] == [
        "Music Matchness: the matchness between dance and music",
        "Motion Naturalness: the naturalness of the dance motions",
        "Motion Multimodality: the multimodality of the dances",
    ]
    for radio, v in zip(at.radio, (4, 3, 5)):
        radio.set_value(v)
    at.button[-1].click()  # Submit and go on
    at.run()
    got = [(r.rater, r.trial, r.scale, r.score) for r in read_ratings(tiny_study, study)]
    assert got == [
        ("ann", order[0], "matchness", 4),
        ("ann", order[0], "naturalness", 3),
        ("ann", order[0], "multimodality", 5),
    ]
    assert shown(at) == order[1]
    again = open_page(tiny_study, monkeypatch)  # a new tab: the same name resumes at the next trial
    sign_in(again, "ann")
    assert shown(again) == order[1]


def test_a_missing_answer_stores_nothing(tiny_study, monkeypatch):
    at = open_page(tiny_study, monkeypatch)
    sign_in(at, "bo")
    at.radio[0].set_value(2)
    at.button[-1].click()
    at.run()
    assert "naturalness, multimodality is missing" in at.error[0].value
    assert read_ratings(tiny_study, read_study(tiny_study)) == []


def test_a_page_served_to_the_network_asks_for_its_token(tiny_study, monkeypatch):
    """``study serve --address`` other than loopback sets a token: without it the page shows nothing of the study."""
    app = PAGE.parents[1] / "study_app.py"
    monkeypatch.setenv("CHOREO_STUDY_TOKEN", "s3cret-token")
    monkeypatch.setattr(sys, "argv", ["study_app.py", str(tiny_study)])
    at = AppTest.from_file(str(app), default_timeout=60)
    at.run()
    assert any("needs its access token" in e.value for e in at.error) and not at.text_input
    at = AppTest.from_file(str(app), default_timeout=60)
    at.query_params["token"] = "wrong"
    at.run()
    assert any("needs its access token" in e.value for e in at.error)
    at = AppTest.from_file(str(app), default_timeout=60)
    at.query_params["token"] = "s3cret-token"
    at.run()
    assert not at.exception and not at.error and at.text_input  # the rater's name field: the page itself
