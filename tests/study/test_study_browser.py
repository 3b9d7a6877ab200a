"""The rating page in a real Chromium: three raters complete a small study (two songs, three systems), one closes
the tab midway and resumes; the report's figures equal those computed here from the stored ratings.

Screenshots go to ``artifacts/screenshots/``. Without Chromium or Playwright these tests skip, except under
``CI=true`` where they fail (as the annotator's browser tests).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import krippendorff
import pandas as pd
import pytest
from servers import free_port

from choreo.annotator.launch import streamlit_command
from choreo.baselines.study.io import RATINGS_FILE, read_sessions, read_study
from choreo.cli import main

REPO = Path(__file__).resolve().parents[2]
SHOTS = REPO / "artifacts" / "screenshots"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run"]
TIMEOUT_MS = 90_000
QUESTIONS = {
    "matchness": "the matchness between dance and music",
    "naturalness": "the naturalness of the dance motions",
    "multimodality": "the multimodality of the dances",
}
BASE = {"expert": 4, "ngram": 3, "anchor": 1}
SHIFT = {"ann": 0, "bo": 1, "cy": -1}


def score(rater: str, system: str, scale: str) -> int:
    """What each simulated rater gives: by system, a rater's own leniency, a little by scale."""
    return max(0, min(5, BASE[system] + SHIFT[rater] + (scale == "multimodality") * (rater == "cy")))


def _need_browser():
    try:
        from playwright.sync_api import sync_playwright  # noqa: F401
    except ImportError:
        reason = "playwright is not installed (pip install -e '.[test]')"
    else:
        if Path(CHROMIUM).exists():
            return
        reason = f"Chromium not found at {CHROMIUM} (apt-get install chromium)"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(reason)
    pytest.skip(reason)


@pytest.fixture(scope="module")
def served(study_template, tmp_path_factory, module_servers):
    _need_browser()
    root = tmp_path_factory.mktemp("served") / "study"
    shutil.copytree(study_template / "study", root)
    port = free_port()
    p = module_servers.start(
        streamlit_command(REPO / "annotator" / "study_app.py", [str(root)], port, server_fileWatcherType="none"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    module_servers.wait_healthy(p, port, timeout_s=60)
    return f"http://127.0.0.1:{port}", root


@pytest.fixture(scope="module")
def browser(served):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        yield b
        b.close()


def settle(page) -> None:
    page.wait_for_timeout(300)
    page.wait_for_selector('[data-testid="stApp"][data-test-script-state="notRunning"]', timeout=TIMEOUT_MS)
    page.wait_for_timeout(100)


def open_page(browser, url: str):
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = ctx.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    page.goto(url)
    settle(page)
    return ctx, page


def sign_in(page, name: str) -> None:
    page.get_by_label("Your name (use the same one to continue later)").fill(name)
    page.get_by_text("I agree to take part", exact=False).click()
    page.get_by_role("button", name="Start").click()
    settle(page)


def shown_trial(page) -> str:
    caption = page.locator('[data-testid="stCaptionContainer"]').first.inner_text()
    return caption.rsplit("·", 1)[1].strip()


def rate_shown(page, study, rater: str) -> str:
    trial = shown_trial(page)
    system = study.trial(trial).system
    for scale, question in QUESTIONS.items():
        box = page.locator('[data-testid="stRadio"]').filter(has_text=question)
        box.get_by_text(str(score(rater, system, scale)), exact=True).click()
    page.get_by_role("button", name="Submit and go on").click()
    settle(page)
    return trial


def shot(page, name: str) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{name}.png"))


def test_three_raters_one_resuming_and_the_report(served, browser, capsys):
    url, folder = served
    study = read_study(folder)
    seen: dict[str, list[str]] = {}
    for rater in ("ann", "bo", "cy"):
        ctx, page = open_page(browser, url)
        shot(page, "study-consent")
        sign_in(page, rater)
        text = page.locator('[data-testid="stMain"]').inner_text()
        assert not {"expert", "ngram", "anchor"} & set(text.lower().split())  # the systems stay hidden
        if rater == "ann":
            shot(page, "study-rating")
        seen[rater] = []
        for k in range(len(study.trials)):
            if rater == "bo" and k == 3:  # bo closes the tab midway, opens the page again and gives the same name
                ctx.close()
                ctx, page = open_page(browser, url)
                sign_in(page, rater)
                assert "bo: 3 of 6 dances rated" in page.locator('[data-testid="stMain"]').inner_text()
            seen[rater].append(rate_shown(page, study, rater))
        assert "All dances rated" in page.locator('[data-testid="stMain"]').inner_text()
        ctx.close()
    sessions = read_sessions(folder, study)
    for rater, order in seen.items():
        assert order == list(sessions[rater].order)  # shown in the order drawn and recorded for the rater
    assert len({tuple(o) for o in seen.values()}) > 1  # drawn per rater

    stored = pd.read_json(folder / RATINGS_FILE, lines=True)
    assert len(stored) == 3 * 6 * 3 and not stored.duplicated(["rater", "trial", "scale"]).any()
    stored["system"] = stored["trial"].map({t.trial: t.system for t in study.trials})
    for r in stored.itertuples():
        assert r.score == score(r.rater, r.system, r.scale)
    assert main(["study", "report", str(folder), "--format", "json", "--resamples", "300"]) == 0
    rep = json.loads(capsys.readouterr().out)
    # the figures again, independently: means by pandas, alpha by the krippendorff package on the stored scores
    want = stored.groupby(["system", "scale"])["score"].mean()
    got = {(m["system"], m["scale"]): m["mean"] for m in rep["means"]}
    assert got == {k: pytest.approx(v) for k, v in want.items()}
    for scale in QUESTIONS:
        data = stored[stored["scale"] == scale].pivot(index="rater", columns="trial", values="score")
        a = krippendorff.alpha(data.to_numpy(float), level_of_measurement="ordinal", value_domain=range(6))
        assert rep["krippendorff_alpha_ordinal"][scale] == pytest.approx(a)
    assert [r["flagged"] for r in rep["raters"]] == [False, False, False]  # the reference above the anchor for all
    assert rep["n_raters"] == 3 and rep["n_ratings"] == 54
