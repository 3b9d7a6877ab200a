"""End to end in a real Chromium (Debian's, driven by Playwright): annotate, save, reload, undo, two annotators, upload
a C3D.

Screenshots of every page go to ``artifacts/screenshots/``. Without Chromium or
Playwright these tests skip, except under ``CI=true`` where they fail.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from servers import free_port

from choreo.annotator.launch import streamlit_command
from choreo.dataset.choreography import history, latest, steps_of
from choreo.dataset.demo import synth_markers, write_c3d
from choreo.dataset.store import Dataset

REPO = Path(__file__).resolve().parents[2]
SHOTS = REPO / "artifacts" / "screenshots"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
# A bound for a page that never answers, not a speed check (benchmarks/ times the app): on CI the browser tests share
# two cores with feature extraction and model training, and a page can take tens of seconds to answer then.
TIMEOUT_MS = 90_000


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
def server(demo_template, tmp_path_factory, module_servers):
    """The app on a fresh copy of the demo, on localhost; stopped (and checked gone) after the module."""
    _need_browser()
    root = tmp_path_factory.mktemp("e2e") / "demo"
    shutil.copytree(demo_template, root)
    yield _serve(module_servers, root), Dataset.open(root)


def _serve(module_servers, root: Path) -> str:
    """The app on ``root``, on localhost (stopped with the module's servers); its address."""
    port = free_port()
    p = module_servers.start(
        streamlit_command(REPO / "annotator" / "app.py", [str(root)], port, server_fileWatcherType="none"),
        # bursts end by Save, switch or page here (the idle end is AppTest's): counts stay exact on a slow machine
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "CHOREO_BURST_IDLE_S": "3600"},
    )
    module_servers.wait_healthy(p, port, timeout_s=60)
    return f"http://127.0.0.1:{port}"


@pytest.fixture(scope="module")
def browser(server):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        yield b
        b.close()


def page_of(browser, url: str):
    ctx = browser.new_context(viewport={"width": 1500, "height": 2400})
    page = ctx.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    page.goto(url)
    settle(page)
    return page


def settle(page) -> None:
    """Wait until the script run the last interaction started has finished."""
    # The browser learns that a run started only after the server says so: give it a moment, then wait for the end.
    page.wait_for_timeout(300)
    page.wait_for_selector('[data-testid="stApp"][data-test-script-state="notRunning"]', timeout=TIMEOUT_MS)
    page.wait_for_timeout(100)


def shot(page, name: str) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{name}.png"), full_page=True)


def choose(page, label: str, text: str) -> None:
    box = page.locator('[data-testid="stSelectbox"]').filter(has=page.get_by_text(label, exact=True)).first
    box.locator("input").click()
    page.keyboard.type(text)
    page.get_by_role("option").filter(has_text=text).first.click()
    settle(page)


def selected(page, label: str) -> str:
    """What a selectbox shows as chosen."""
    box = page.locator('[data-testid="stSelectbox"]').filter(has=page.get_by_text(label, exact=True)).first
    return box.locator("input").input_value() or box.inner_text()


def number(page, label: str, value: int, until=None) -> None:
    """Type a number and commit it; ``until`` (a locator) shows the app took it (typing during a rerun can be lost)."""
    field = page.get_by_label(label, exact=True)
    for _ in range(3):
        field.fill(str(value))
        field.press("Enter")
        settle(page)
        if until is None:
            return
        try:
            until.first.wait_for(timeout=5000)
            return
        except Exception:
            continue
    shot(page, "failure")
    raise AssertionError(f"the app did not take {label} = {value}")


def click(page, name) -> None:
    try:
        page.get_by_role("button", name=name).first.click()
    except Exception:
        shot(page, "failure")  # what the page showed instead, for the test's reader
        raise
    settle(page)


def current(ds: Dataset, cid: str):
    ch = latest(ds.read("choreographies")).set_index("choreography_id").loc[cid]
    return ch, [str(c) for c in steps_of(ds.read("steps"), cid, int(ch["revision"]))["cau"]]


def seen(ds: Dataset, cid: str, who: str) -> list[str]:
    """The steps the person works on: their working copy (autosaved edits not yet a revision), else the newest
    revision."""
    from choreo.dataset.annotation import read_working_copy

    wc = read_working_copy(ds, cid, who)
    return [s.cau for s in wc.specs] if wc is not None else current(ds, cid)[1]


def revisions(ds: Dataset) -> set[tuple[str, int, str]]:
    """Every (dance, revision, annotator) in the dataset."""
    ch = ds.read("choreographies")
    return {(str(c), int(r), str(a)) for c, r, a in zip(ch["choreography_id"], ch["revision"], ch["annotator"])}


def _approved_dance(ds: Dataset, track_id: str, annotator: str, reviewer: str) -> str:
    """A dance by ``annotator`` on ``track_id``, submitted and approved by ``reviewer``: someone else's finished
    work."""
    from choreo.dataset import annotation
    from choreo.dataset.choreography import StepSpec
    from choreo.dataset.music.pipeline import load_grid

    grid = load_grid(ds, track_id)[1]
    row = annotation.new_dance(ds, track_id, annotator, grid.times_s, 0, (StepSpec("C-1-1", 4), StepSpec("C-2-1", 4)))
    rev = annotation.submit(ds, row.choreography_id, 1, (StepSpec("C-1-1", 4), StepSpec("C-2-1", 4)), annotator)
    annotation.review(ds, row.choreography_id, rev, reviewer, True)
    return row.choreography_id


def test_every_edit_lands_in_the_chosen_dance(server, browser):
    """Two dances on one track, A's approved and B's new one: B saves and keeps editing; every revision is B's."""
    url, ds = server
    a_cid = _approved_dance(ds, "demo-chacha", "Ari", "Rita")
    a_before = len(history(ds, a_cid))
    page = page_of(browser, f"{url}/annotate?annotator=Bea&track=demo-chacha")
    choose(page, "Dance", "+ new dance")
    click(page, "Create the dance")
    b_cid = "DANCE_C_demo-chacha_Bea"
    page.get_by_text(f"{b_cid} - revision 1").wait_for()
    beat, revs = 1, [1]
    ops = [("C-1-1", 4), ("C-2-1", 4), ("C-1-1", 4), ("C-3-1", 8), ("C-2-1", 4), ("C-1-1", 4)]
    for i, (cau, n) in enumerate(ops):
        choose(page, "CAU", cau)
        place = re.compile(f"^Place {cau} at beat {beat}$")
        if i == 0:
            number(page, "At dance beat", beat, until=page.get_by_role("button", name=place))
        click(page, place)
        page.get_by_text(f"place {cau} ({n} beats) at beat {beat}").first.wait_for()
        beat += n
        if (
            i % 2 == 1
        ):  # a save after every second placement: the label changes its revision, the selector must not move
            click(page, re.compile("^Save now"))
            page.get_by_text(re.compile(r"saved revision \d+: autosave: 2 edits")).first.wait_for()
        rev = int(current(ds, b_cid)[0]["revision"])
        revs.append(rev)
        # The page still shows B's dance: its caption, and the dance selector.
        page.get_by_text(re.compile(f"^{b_cid} - revision {rev} by Bea")).first.wait_for(timeout=5000)
        assert b_cid in selected(page, "Dance")
        assert seen(ds, b_cid, "Bea") == ["NIL"] + [c for c, _ in ops[: i + 1]]
    click(page, "Insert NIL")
    click(page, "Undo")  # back to the revision: nothing is kept, nothing to save
    assert not page.get_by_role("button", name=re.compile("^Save now")).count()
    row, caus = current(ds, b_cid)
    assert caus == ["NIL"] + [c for c, _ in ops]
    assert row["annotator"] == "Bea" and row["status"] == "draft"
    assert revs == sorted(revs) and list(history(ds, b_cid)["revision"]) == [1, 2, 3, 4]  # one revision per save
    a_hist = history(ds, a_cid)
    assert len(a_hist) == a_before and a_hist.iloc[-1]["status"] == "approved"  # A's dance was never touched
    shot(page, "annotate-two-dances")

    choose(page, "Dance", a_cid)  # A's approved dance: an edit asks first, and Cancel leaves it alone
    page.get_by_text(re.compile(f"^{a_cid} - revision {a_before} by Rita")).first.wait_for()
    click(page, "Insert NIL")
    page.get_by_text("This sends Ari's approved dance back to draft").first.wait_for()
    shot(page, "annotate-asks-first")
    click(page, "Cancel")
    assert len(history(ds, a_cid)) == a_before
    click(page, "Insert NIL")
    click(page, "Yes, edit this dance")
    click(page, re.compile("^Save now"))
    page.get_by_text(f"saved revision {a_before + 1}").first.wait_for()
    assert history(ds, a_cid).iloc[-1][["annotator", "status"]].tolist() == ["Bea", "draft"]
    assert list(history(ds, b_cid)["annotator"]) == ["Bea"] * 4
    page.context.close()


def test_two_people_close_the_tab_mid_burst_reopen_and_save(server, browser):
    """Two people, many autosaved edits each; one closes the tab mid-burst, reopens the dance, goes on and saves.

    Nothing is lost, each dance holds one revision per burst, the copy is only its
    author's, no revision is ever deleted and every one lands in the dance it was made in.
    """
    url, ds = server
    before = revisions(ds)
    pages, cids = {}, {}
    for who in ("Gus", "Hana"):
        pages[who] = page_of(browser, f"{url}/annotate?annotator={who}&track=demo-waltz")
        choose(pages[who], "Dance", "+ new dance")
        click(pages[who], "Create the dance")
        cids[who] = f"DANCE_W_demo-waltz_{who}"
        pages[who].get_by_text(f"{cids[who]} - revision 1").wait_for()
    want = {who: ["NIL"] for who in pages}
    for k in range(5):  # the two edit in turns
        for who, cau in (("Gus", "W-1-1"), ("Hana", "W-2-1")):
            page = pages[who]
            if k == 0:
                choose(page, "CAU", cau)
            click(page, re.compile(f"^Place {cau} at beat {1 + 3 * k}$"))
            page.get_by_text(f"place {cau} (3 beats) at beat {1 + 3 * k}").first.wait_for()
            want[who].append(cau)
    assert all(seen(ds, cids[w], w) == want[w] for w in pages) and all(len(history(ds, cids[w])) == 1 for w in pages)
    shot(pages["Gus"], "annotate-burst-kept")
    pages["Gus"].context.close()  # Gus's tab closes mid-burst: no revision, no prompt, nothing lost
    click(pages["Hana"], re.compile("^Save now"))
    pages["Hana"].get_by_text("saved revision 2: autosave: 5 edits").first.wait_for()

    # Hana looks at Gus's dance: she sees its revision, not Gus's working copy.
    choose(pages["Hana"], "Dance", cids["Gus"])
    pages["Hana"].get_by_text(re.compile(f"^{cids['Gus']} - revision 1 by Gus \\(draft\\) - 1 steps")).first.wait_for()
    assert not pages["Hana"].get_by_text("restored your").count()

    page = page_of(browser, f"{url}/annotate?annotator=Gus&track=demo-waltz&dance={cids['Gus']}")  # Gus reopens it
    page.get_by_text("restored your 5 unsaved edits").first.wait_for()
    page.get_by_text(re.compile(f"^{cids['Gus']} - revision 1 by Gus \\(draft\\) - 6 steps")).first.wait_for()
    shot(page, "annotate-burst-restored")
    choose(page, "CAU", "W-4-1")
    click(page, re.compile("^Place W-4-1 at beat 16$"))
    page.get_by_text("place W-4-1 (3 beats) at beat 16").first.wait_for()
    click(page, re.compile("^Save now"))
    page.get_by_text("saved revision 2: autosave: 6 edits").first.wait_for()
    assert current(ds, cids["Gus"])[1] == want["Gus"] + ["W-4-1"] and current(ds, cids["Hana"])[1] == want["Hana"]

    after = revisions(ds)
    assert before <= after  # no revision was ever deleted
    new = after - before
    assert new == {
        (cids["Gus"], 1, "Gus"),
        (cids["Gus"], 2, "Gus"),
        (cids["Hana"], 1, "Hana"),
        (cids["Hana"], 2, "Hana"),
    }
    page.context.close()
    pages["Hana"].context.close()


def test_annotate_a_dance_save_reload_undo(server, browser):
    url, ds = server
    page = page_of(browser, f"{url}/annotate?annotator=Ana&track=demo-waltz")
    choose(page, "Dance", "+ new dance")
    click(page, "Create the dance")
    cid = "DANCE_W_demo-waltz_Ana"
    page.get_by_text(f"{cid} - revision 1").wait_for()
    beat = 1  # a new dance starts with one NIL wait
    for cau, n in [
        ("W-0-1", 6),
        ("W-1-1", 3),
        ("W-2-1", 3),
        ("W-3-1", 6),
        ("W-4-1", 3),
        ("W-1-1", 3),
        ("W-2-1", 3),
        ("W-3-1", 6),
    ]:
        choose(page, "CAU", cau)
        place = re.compile(f"^Place {cau} at beat {beat}$")
        if beat == 1:  # later the beat moves on to the end of the step just placed
            number(page, "At dance beat", beat, until=page.get_by_role("button", name=place))
        click(page, place)
        page.get_by_text(f"place {cau} ({n} beats) at beat {beat}").first.wait_for()
        beat += n
    assert seen(ds, cid, "Ana") == ["NIL", "W-0-1", "W-1-1", "W-2-1", "W-3-1", "W-4-1", "W-1-1", "W-2-1", "W-3-1"]
    shot(page, "annotate-edit")

    click(page, "Undo")
    page.get_by_text("undo: place W-3-1 (6 beats) at beat 28").first.wait_for()
    assert seen(ds, cid, "Ana")[-1] == "W-2-1"
    click(page, "Redo")
    page.get_by_text("redo: place W-3-1 (6 beats) at beat 28").first.wait_for()
    assert seen(ds, cid, "Ana")[-1] == "W-3-1"

    page.reload()  # a new session: the edits come back from Ana's working copy, on revision 1
    settle(page)
    page.get_by_text("restored your 10 unsaved edits").first.wait_for()
    page.get_by_text(f"{cid} - revision 1 by Ana (draft) - 9 steps, 34 beats").wait_for()
    click(page, re.compile("^Save now"))
    page.get_by_text(f"{cid} - revision 2 by Ana (draft) - 9 steps, 34 beats").wait_for()
    page.locator(".js-plotly-plot").first.wait_for()  # the figure with the steps as blocks

    page.get_by_text("Preview", exact=True).click()
    settle(page)
    player = page.frame_locator("iframe").first  # the one player of music and motion
    player.locator("#motion.js-plotly-plot").wait_for()  # plotly marks the div it drew into
    player.locator("#music").evaluate("a => { a.muted = true; return a.play(); }")
    page.wait_for_timeout(1500)
    assert "s into the dance" in player.locator("#clock").inner_text()  # the audio's clock moved the animation
    shot(page, "annotate-preview")
    page.get_by_text("Review & history", exact=True).click()
    settle(page)
    shot(page, "annotate-history")
    page.get_by_text("Grid", exact=True).click()
    settle(page)
    shot(page, "annotate-grid")
    page.context.close()


def test_two_annotators_conflict_in_two_browsers(server, browser):
    url, ds = server
    a = page_of(browser, f"{url}/annotate?annotator=Ana&track=demo-chacha&dance=DEMO_C_1")
    b = page_of(browser, f"{url}/annotate?annotator=Bo&track=demo-chacha&dance=DEMO_C_1")
    base = int(current(ds, "DEMO_C_1")[0]["revision"])
    click(a, "Insert NIL")
    click(a, "Yes, edit this dance")  # demo's approved dance: asked first
    click(b, "Duplicate")  # Bo's edit, unsaved, on the revision Ana is editing too
    click(b, "Yes, edit this dance")
    click(a, re.compile("^Save now"))
    a.get_by_text(f"saved revision {base + 1}").first.wait_for()
    click(b, re.compile("^Save now"))
    b.get_by_text(f"revision {base + 1} was saved by Ana").first.wait_for()
    assert current(ds, "DEMO_C_1")[0]["revision"] == base + 1  # Bo's save was refused, Ana's is intact
    shot(b, "annotate-conflict")
    click(b, "Merge: replay my edits onto theirs")
    b.get_by_text("merged 1 of your edits").first.wait_for()
    row, caus = current(ds, "DEMO_C_1")
    assert row["annotator"] == "Bo" and caus[:2] == ["NIL", "NIL"] and len(caus) == 11 + 2
    assert list(history(ds, "DEMO_C_1")["annotator"])[-2:] == ["Ana", "Bo"]
    a.context.close()
    b.context.close()


def dance_options(page) -> list[str]:
    """The labels the Dance selector offers (its list opened, read and closed again)."""
    box = page.locator('[data-testid="stSelectbox"]').filter(has=page.get_by_text("Dance", exact=True)).first
    box.locator("input").click()
    page.get_by_role("option").first.wait_for()
    out = page.get_by_role("option").all_inner_texts()
    page.keyboard.press("Escape")
    return out


def test_a_dance_someone_else_creates_is_offered_at_the_next_edit(server, browser):
    """Ines edits her dance on the Waltz while Jon creates one there from his own tab. An Edit click reruns only
    the Edit view, yet Ines's next click makes her Dance list offer Jon's dance; her page stays on her dance and
    each of her edits lands in it, before and after."""
    from choreo.dataset import annotation
    from choreo.dataset.music.pipeline import load_grid

    url, ds = server
    page = page_of(browser, f"{url}/annotate?annotator=Ines&track=demo-waltz")
    choose(page, "Dance", "+ new dance")
    click(page, "Create the dance")
    i_cid = "DANCE_W_demo-waltz_Ines"
    page.get_by_text(f"{i_cid} - revision 1").wait_for()
    before = seen(ds, i_cid, "Ines")
    click(page, "Insert NIL")
    assert not any("Jon" in o for o in dance_options(page))
    j_cid = annotation.new_dance(ds, "demo-waltz", "Jon", load_grid(ds, "demo-waltz")[1].times_s, 4).choreography_id
    click(page, "Insert NIL")  # Ines's next edit, in the fragment
    # The page's run follows the fragment's: on a loaded machine (CI trains models beside this test) it may start
    # seconds later, so the bound is the one for a page that never answers, not a speed check.
    deadline = time.monotonic() + TIMEOUT_MS / 1000
    while True:
        settle(page)
        offered = dance_options(page)
        if any(j_cid in o and "by Jon" in o for o in offered):
            break
        if time.monotonic() > deadline:
            shot(page, "failure")
            raise AssertionError(f"Jon's new dance is not offered: {offered}")
        page.wait_for_timeout(500)
    assert i_cid in selected(page, "Dance")  # still her dance
    click(page, "Insert NIL")
    assert seen(ds, i_cid, "Ines") == ["NIL"] * 3 + before
    assert current(ds, j_cid)[1] == seen(ds, j_cid, "Jon")  # nothing of Ines's went into Jon's dance
    assert {a for c, _, a in revisions(ds) if c == j_cid} == {"Jon"}
    shot(page, "annotate-new-dance-of-another")
    page.context.close()


def test_upload_c3d_and_define_a_clip(server, browser, tmp_path):
    url, ds = server
    src = tmp_path / "session 3.c3d"
    write_c3d(src, synth_markers(240, 90.0, seed=3))
    page = page_of(browser, f"{url}/library?annotator=Ana")
    page.get_by_text("Upload C3D files").click()
    page.locator('input[type="file"]').set_input_files(str(src))
    settle(page)
    click(page, "Add to the library")
    page.get_by_text("added as session-3").wait_for()
    choose(page, "Clip", "+ new clip")
    choose(page, "CAU", "W-4-1")
    click(page, "Define clip")
    try:
        page.get_by_text("saved clip W-4-1@session-3").wait_for()
    except Exception:
        shot(page, "failure")
        raise
    clip = ds.read("clips").set_index("clip_id").loc["W-4-1@session-3"]
    assert (clip["c3d_id"], clip["cau"], clip["start_frame"], clip["n_beats"]) == ("session-3", "W-4-1", 0.0, 3)
    page.locator(".js-plotly-plot").first.wait_for()
    shot(page, "library-clip")
    page.get_by_text("Gap report", exact=True).click()
    settle(page)
    shot(page, "library-gaps")
    page.context.close()


@pytest.mark.parametrize(
    "path, title", [("", "Tracks"), ("agreement", "Agreement"), ("validate", "Validate"), ("export", "Export")]
)
def test_screenshots_of_the_other_pages(server, browser, path, title):
    url, _ = server
    page = page_of(browser, f"{url}/{path}?annotator=Ana")
    page.get_by_role("heading", name=title).first.wait_for()
    if path == "":
        page.locator('[data-testid="stDataFrame"] canvas').first.wait_for()
        page.wait_for_timeout(500)
    assert not page.locator('[data-testid="stException"]').count()
    shot(page, title.lower())
    page.context.close()


def test_the_persons_context_stays_across_pages_links_and_reloads(server, browser):
    url, ds = server
    page = page_of(browser, f"{url}/tracks?annotator=Cleo")
    table = page.locator('[data-testid="stDataFrame"]').first
    table.locator("canvas").first.wait_for()
    page.wait_for_timeout(500)
    box = table.locator("canvas").first.bounding_box()
    page.mouse.click(box["x"] + 16, box["y"] + 35 + 17)  # the selection box of the first row (demo-waltz)
    try:
        page.get_by_role("heading", name="Annotate").first.wait_for()
    except Exception:
        shot(page, "failure")
        raise
    settle(page)
    assert (
        "/annotate" in page.url and "annotator=Cleo" in page.url and "track=demo-waltz" in page.url
    )  # same tab, name kept
    assert "demo-waltz" in selected(page, "Track")
    page.get_by_text("Autosave every edit").click()  # off
    settle(page)
    choose(page, "CAU", "W-3-1")  # the Edit view's fields, left as Cleo set them
    number(page, "Beats", 4)
    page.get_by_text("bars", exact=True).click()
    settle(page)
    # the lane's ruler counts bars: the app has the change
    page.wait_for_function("() => window.__choreoLane && window.__choreoLane.d.axis === 'bars'")
    for name in ("Library", "Annotate"):
        page.locator('[data-testid="stSidebar"]').get_by_role("link", name=name, exact=True).click()
        settle(page)
    assert page.get_by_label("Your name", exact=True).input_value() == "Cleo"
    assert page.get_by_label("Autosave every edit", exact=True).is_checked() is False
    assert "W-3-1" in selected(page, "CAU") and page.get_by_label("Beats", exact=True).input_value() == "4"
    assert page.get_by_role("radio", name="bars").is_checked()
    page.get_by_role("button", name=re.compile("Place W-3-1 at beat")).wait_for()
    page.wait_for_url(re.compile("annotator=Cleo.*autosave=off|autosave=off.*annotator=Cleo"))
    page.reload()
    settle(page)
    page.get_by_text("Saving as Cleo").wait_for()
    from playwright.sync_api import expect

    expect(page.get_by_label("Your name", exact=True)).to_have_value("Cleo", timeout=5000)
    assert page.get_by_label("Autosave every edit", exact=True).is_checked() is False
    # An unsaved edit: closing or reloading the tab asks first.
    choose(page, "Dance", "+ new dance")
    click(page, "Create the dance")
    click(page, "Insert NIL")
    page.get_by_role("button", name=re.compile("Save draft \\(unsaved changes\\)")).wait_for()
    shot(page, "annotate-unsaved")
    dialogs: list[str] = []
    page.on("dialog", lambda d: (dialogs.append(d.type), d.dismiss()))
    try:
        page.reload(timeout=3000)  # dismissing the question keeps the page: the reload does not happen
    except Exception:
        pass
    assert dialogs == ["beforeunload"]
    assert page.get_by_role("button", name=re.compile("Save draft \\(unsaved changes\\)")).count() == 1
    page.context.close()


BEAT_XY_JS = """([name, beat]) => {
  // page coordinates of a trace's point: the beat mark of a dance beat, or the middle of a step block
  const gd = [...document.querySelectorAll('.js-plotly-plot')].find(g => g.data && g.data.some(d => d.name === name));
  const k = gd.data.findIndex(d => d.name === name);
  const tr = gd._fullData[k];
  const xa = gd._fullLayout[tr.xaxis.replace('x', 'xaxis')], ya = gd._fullLayout[tr.yaxis.replace('y', 'yaxis')];
  let x;
  if (name === 'dance beats') { const i = tr.customdata.findIndex(c => c[0] === beat); x = tr.x[i]; }
  else { x = tr.base[beat] + tr.x[beat] / 2; }
  const r = gd.getBoundingClientRect();
  return [r.left + xa._offset + xa.l2p(x), r.top + ya._offset + ya.d2p(name === 'dance beats' ? 'beats' : 'steps')];
}"""


# The music chart's plot area and the steps lane's, in page coordinates: [left, width] each.
PLOT_AREAS_JS = """() => {
  const g = [...document.querySelectorAll('.js-plotly-plot')]
    .find(g => g._fullLayout && g._fullLayout.meta === 'choreo-music');
  const L = window.__choreoLane, r = L.plot.getBoundingClientRect(), geo = L.geometry();
  return [[g.getBoundingClientRect().left + g._fullLayout._size.l, g._fullLayout._size.w], [r.left + geo.off, geo.len]];
}"""
# The page position of dance beat ``b`` on the steps lane's ruler, or of step ``i``'s middle.
LANE_BEAT_XY_JS = """(b) => {
  const L = window.__choreoLane; L.box.scrollIntoView({block: 'center'}); L.draw();
  const r = L.plot.getBoundingClientRect(), rows = L.rows();
  return [r.left + L.x(L.beatTime(b)), r.top + rows.ruler[0] + rows.ruler[1] / 2];
}"""
LANE_STEP_XY_JS = """(i) => {
  const L = window.__choreoLane; L.box.scrollIntoView({block: 'center'}); L.draw();
  const r = L.layer.querySelector('[data-i="' + i + '"]').getBoundingClientRect();
  return [r.left + r.width / 2, r.top + r.height / 2];
}"""


def point_xy(page, trace: str, i: int) -> tuple[float, float]:
    return tuple(page.evaluate(BEAT_XY_JS, [trace, i]))


def test_the_figure_is_where_you_edit(server, browser):
    url, ds = server
    page = page_of(browser, f"{url}/annotate?annotator=Dora&track=demo-waltz")
    page.get_by_text("Grid", exact=True).click()  # on another view when she starts a dance
    settle(page)
    choose(page, "Dance", "+ new dance")
    click(page, "Create the dance")
    cid = "DANCE_W_demo-waltz_Dora"
    page.get_by_text(f"{cid} - revision 1").wait_for()
    # The new dance opens in the Edit view, and the view selector says so (it read Edit over the Grid view).
    page.get_by_role("button", name="Insert NIL").wait_for()  # the edit fragment draws after the caption, under load
    assert page.get_by_role("radio", name="Edit").is_checked()
    # The Edit view is drawn again after the new-dance form: the palette's first CAU shows its own 6 beats, the
    # number the server would place (the browser drew the field anew from its least, 1, while the server kept 6).
    assert "W-0-1 - 6 beats" in selected(page, "CAU") and page.get_by_label("Beats", exact=True).input_value() == "6"
    page.get_by_text("Click places it").click()
    settle(page)
    for cau, beat in (("W-1-1", 1), ("W-2-1", 4), ("W-4-1", 7)):
        choose(page, "CAU", cau)
        page.wait_for_function("(c) => window.__choreoLane.d.cau === c && window.__choreoLane.d.places", arg=cau)
        page.mouse.click(*page.evaluate(LANE_BEAT_XY_JS, beat))  # on the steps lane: the CAU goes on that beat
        try:
            page.get_by_text(f"place {cau} (3 beats) at beat {beat}").first.wait_for(timeout=30000)
        except Exception:
            shot(page, "failure")
            raise
    assert seen(ds, cid, "Dora") == ["NIL", "W-1-1", "W-2-1", "W-4-1"]
    shot(page, "annotate-figure-placed")
    # The music chart and the steps lane: their plot areas start and end at the same place on the page, so a beat
    # of the music stands over the step on it.
    left, width = zip(*page.evaluate(PLOT_AREAS_JS))
    assert len(left) == 2 and max(left) - min(left) < 1 and max(width) - min(width) < 1
    # A band dragged across steps 1 and 2 (on the ruler under them) selects them; Duplicate repeats them.
    (x1, y), (x2, _) = page.evaluate(LANE_BEAT_XY_JS, 2), page.evaluate(LANE_BEAT_XY_JS, 6)
    page.mouse.move(x1, y)
    page.mouse.down()
    page.mouse.move((x1 + x2) / 2, y, steps=5)
    page.mouse.move(x2, y, steps=5)
    page.mouse.up()
    page.wait_for_function("() => JSON.stringify(window.__choreoLane.sel) === '[1,2]'")
    page.get_by_text("selected steps 1-2").first.wait_for()
    page.wait_for_function("() => !window.__choreoLane.queue.length")
    settle(page)
    click(page, "Duplicate")
    page.get_by_text("duplicate steps 1-2").first.wait_for()
    assert seen(ds, cid, "Dora") == ["NIL", "W-1-1", "W-2-1", "W-1-1", "W-2-1", "W-4-1"]
    # With click places off, a click on a beat moves the cursor only.
    page.get_by_text("Click places it").click()
    settle(page)
    page.wait_for_function("() => !window.__choreoLane.d.places")
    page.mouse.click(*page.evaluate(LANE_BEAT_XY_JS, 4))
    page.get_by_role("button", name=re.compile(r"^Place W-4-1 at beat 4$")).wait_for()
    assert len(seen(ds, cid, "Dora")) == 6
    page.context.close()


def test_new_dance_start_by_click_keys_and_exact_playback(server, browser):
    url, ds = server
    from choreo.dataset.music.pipeline import load_grid

    grid = load_grid(ds, "demo-waltz")[1]
    page = page_of(browser, f"{url}/annotate?annotator=Eli&track=demo-waltz")
    choose(page, "Dance", "+ new dance")
    page.mouse.click(*point_xy(page, "dance beats", 5))  # on the new dance's figure the marks count grid beats
    settle(page)
    page.get_by_text(f"Grid beat 5 sounds at {grid.times_s[5]:.2f} s").wait_for()
    click(page, "Create the dance")
    cid = "DANCE_W_demo-waltz_Eli"
    page.get_by_text(f"{cid} - revision 1").wait_for()
    row = current(ds, cid)[0]
    assert int(row["grid_offset_beat"]) == 5 and abs(float(row["start_s"]) - grid.times_s[5]) < 1e-6

    # Keys press the buttons: N waits a beat, Ctrl+Z undoes it, → moves the cursor, P places.
    page.get_by_role("heading", name="Annotate").first.click()
    # The Edit view's script installs the keys when its element mounts, which on a loaded machine can come after
    # the run has ended: a person presses a key once the page is there, so wait for it as they would.
    page.wait_for_function("() => window.__choreoKeys === true")
    page.wait_for_selector(".st-key-btn_nil button:not([disabled])")
    page.keyboard.press("n")  # a wait at the beat cursor: the dance's end, after its opening wait
    settle(page)
    page.get_by_text("insert 1 NIL at step 1").first.wait_for()
    assert seen(ds, cid, "Eli") == ["NIL", "NIL"]
    page.keyboard.press("Control+z")
    settle(page)
    assert seen(ds, cid, "Eli") == ["NIL"]
    choose(page, "CAU", "W-1-1")
    page.get_by_role("heading", name="Annotate").first.click()
    page.keyboard.press("ArrowLeft")  # the undo put the cursor back where the NIL went in (beat 1): one beat back
    settle(page)
    page.get_by_role("button", name=re.compile(r"^Place W-1-1 at beat 0$")).wait_for()
    page.keyboard.press("ArrowRight")
    settle(page)
    page.get_by_role("button", name=re.compile(r"^Place W-1-1 at beat 1$")).wait_for()
    page.keyboard.press("p")
    settle(page)
    page.get_by_text("place W-1-1 (3 beats) at beat 1").first.wait_for()
    assert seen(ds, cid, "Eli") == ["NIL", "W-1-1"]
    page.get_by_role("button", name="Keys").click()
    page.get_by_text("previous / next beat").wait_for()
    shot(page, "annotate-keys")
    page.keyboard.press("Escape")

    # Play from step 1 starts exactly on its beat (grid beat 5 + 1), not on a whole second.
    choose(page, "Play from", "step 1: W-1-1")
    want = float(grid.times_s[6])
    player = page.frame_locator('iframe[title="st.iframe"], iframe').last
    player.get_by_text(f"plays from {want:.3f} s").wait_for()
    got = page.evaluate("document.querySelector('audio').currentTime")
    assert abs(got - want) < 0.02, (got, want)
    page.get_by_text("Click on the beats").click()
    settle(page)
    page.evaluate("(() => { const a = document.querySelector('audio'); a.muted = true; return a.play(); })()")
    page.wait_for_timeout(1200)
    playhead = page.locator("#choreo-playhead")
    assert playhead.is_visible()
    x1 = playhead.bounding_box()["x"]
    page.wait_for_timeout(600)
    assert playhead.bounding_box()["x"] > x1  # it moves with the music
    shot(page, "annotate-playhead")
    page.context.close()


def test_uploads_refuse_non_audio_and_name_duplicates(server, browser, tmp_path):
    url, ds = server
    page = page_of(browser, f"{url}/tracks?annotator=Ana")
    page.get_by_role("heading", name="Add music").wait_for(timeout=90_000)  # after the validation the overview needs
    fake = tmp_path / "not a song.mp3"
    fake.write_text("these are lyrics, not audio\n" * 20)
    page.locator('input[type="file"]').set_input_files(str(fake))
    settle(page)
    click(page, "Add and extract features")
    page.get_by_text("'not a song.mp3': not an audio file (it begins with text").wait_for()
    assert not page.get_by_text("choreo-upload-").count()  # no temporary path in what the user reads
    waltz = tmp_path / "waltz copy.wav"
    waltz.write_bytes(ds.resolve(str(ds.read("tracks").set_index("track_id").loc["demo-waltz", "path"])).read_bytes())
    page.locator('input[type="file"]').set_input_files(str(waltz))
    settle(page)
    click(page, "Add and extract features")
    page.get_by_text("is already track demo-waltz; nothing was added").wait_for()
    shot(page, "tracks-duplicate")
    n_tracks = len(ds.read("tracks"))
    click(page, "Open demo-waltz on Annotate")
    page.get_by_role("heading", name="Annotate").first.wait_for()
    assert "demo-waltz" in selected(page, "Track") and len(ds.read("tracks")) == n_tracks
    page.context.close()


def test_model_draft_in_the_figure_then_accepted(demo, browser, servers, tmp_path):
    """Its own server, on a dataset with features and a trained run (an n-gram: seconds to train)."""
    from choreo.dataset.music.pipeline import run_features

    run_features(demo, ["demo-waltz"], workers=1)
    runs = tmp_path / "runs"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "choreo",
            "train",
            "cau",
            str(demo.root),
            "--model",
            "ngram",
            "-o",
            str(runs / "ngram"),
            "--heldout",
            "0",
        ],
        check=True,
        capture_output=True,
    )
    port = free_port()
    p = servers.start(
        streamlit_command(REPO / "annotator" / "app.py", [str(demo.root)], port, server_fileWatcherType="none"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "CHOREO_RUNS": str(runs)},
    )
    servers.wait_healthy(p, port, timeout_s=60)
    page = page_of(browser, f"http://127.0.0.1:{port}/annotate?annotator=Fay&track=demo-waltz")
    choose(page, "Dance", "+ new dance")
    click(page, "Create the dance")
    cid = "DANCE_W_demo-waltz_Fay"
    page.get_by_text(f"{cid} - revision 1").wait_for()
    page.get_by_text("Model draft", exact=True).click()
    number(page, "to dance beat", 25)
    click(page, "Ask the model for a draft of this span")
    page.get_by_text(re.compile(r"^Draft \(run .*ngram")).wait_for()
    # The draft in its own lane of the steps lane, as tall as the steps', each block with its CAU, in view.
    page.wait_for_function(
        "() => window.__choreoLane && window.__choreoLane.d.draft && window.__choreoLane.d.draft.length"
    )
    lanes = page.evaluate(
        """() => {
      const L = window.__choreoLane, rows = L.rows(), d = L.d.draft[0], t = L.beatTime(d[1]);
      const blocks = [...L.layer.querySelectorAll('.draft')];
      return {draft: rows.draft[1], steps: rows.steps[1], named: blocks.filter(b => b.textContent).length,
              font: Math.min(99, ...blocks.map(b => parseFloat(getComputedStyle(b).fontSize))),
              in_view: t >= L.view[0] && t <= L.view[1]};
    }"""
    )
    assert lanes["draft"] >= 0.6 * lanes["steps"] > 20 and lanes["named"] >= 1 and lanes["in_view"], lanes
    assert 10 <= lanes["font"] < 99, lanes
    shot(page, "annotate-model-draft")
    click(page, "Accept all")
    page.get_by_text(re.compile(r"accepted \d+ steps of the model draft \(run ")).first.wait_for()
    row, caus = current(Dataset.open(demo.root), cid)
    assert "ngram" in row["comment"] and len([c for c in caus if c != "NIL"]) >= 1
    page.context.close()


def test_clip_frame_range_by_typed_frames_and_arrow_keys(server, browser):
    url, ds = server
    page = page_of(browser, f"{url}/library?annotator=Ana&c3d=demo-W")
    choose(page, "Clip", "+ new clip")
    before = page.get_by_text(re.compile(r"^frames \d+-\d+ = ")).first.inner_text()
    end = int(re.match(r"frames \d+-(\d+)", before).group(1))
    number(page, "start frame", 17, until=page.get_by_text(re.compile(rf"^frames 17-{end} = ")))
    field = page.get_by_label("end frame (excluded)", exact=True)
    field.focus()
    field.press("ArrowUp")  # one frame on
    field.press("Enter")
    settle(page)
    page.get_by_text(re.compile(rf"^frames 17-{end + 1} = ")).first.wait_for()
    shot(page, "library-frame-range")
    page.context.close()


def test_a_name_in_the_address_reads_as_typed(server, browser):
    """Markdown, a link, an emoji shortcode and LaTeX in ?annotator= are shown as the characters typed: no bold, no
    link, no emoji, no formula, in the sidebar's line and in the Dance's caption."""
    from urllib.parse import quote

    url, _ = server
    name = "**Eve** [link](http://evil) :smile: $x$ <b>b</b>"
    page = page_of(browser, f"{url}/annotate?annotator={quote(name)}")
    line = page.locator('[data-testid="stSidebar"] [data-testid="stCaptionContainer"]').filter(has_text="Saving as")
    shot(page, "literal-name")
    assert line.first.inner_text().replace("\u2060", "") == f"Saving as {name}"
    assert page.locator('a[href="http://evil"]').count() == 0 and page.locator(".katex").count() == 0
    assert line.first.locator("strong").inner_text().replace("\u2060", "") == name  # the app's own bold, nothing else


ACCOUNTS = {
    "Ada Lind": ("admin", "ada-admin-pw"),
    "Ana Ruiz": ("annotator", "ana-annot-pw"),
    "Rita Sol": ("reviewer", "rita-review-pw"),
}


@pytest.fixture(scope="module")
def accounts_server(demo_template, tmp_path_factory, module_servers):
    """The app on a copy of the demo with accounts (an admin, an annotator, a reviewer), made before any page loads."""
    from choreo.dataset.accounts import add_account, sign_in, sign_out

    _need_browser()
    root = tmp_path_factory.mktemp("e2e-accounts") / "demo"
    shutil.copytree(demo_template, root)
    ds = Dataset.open(root)
    add_account(ds, "Ada Lind", "admin", ACCOUNTS["Ada Lind"][1])
    admin = sign_in(ds, "Ada Lind", ACCOUNTS["Ada Lind"][1], client="cli")
    for name, (role, pw) in ACCOUNTS.items():
        if role != "admin":
            add_account(ds, name, role, pw, by=admin)
    sign_out(ds, admin)
    yield _serve(module_servers, root), ds


def sign_in_as(page, name: str) -> None:
    page.get_by_label("Account name", exact=True).fill(name)
    page.get_by_label("Password", exact=True).fill(ACCOUNTS[name][1])
    click(page, "Sign in")
    page.locator('[data-testid="stSidebar"]').get_by_text(f"Signed in as {name} ({ACCOUNTS[name][0]})").wait_for()


def test_sign_in_then_an_annotator_submits_and_a_reviewer_approves(accounts_server, browser):
    url, ds = accounts_server
    ana = page_of(browser, f"{url}/annotate?annotator=Mallory&track=demo-waltz")
    ana.get_by_role("button", name="Sign in").wait_for()
    assert ana.get_by_label("Your name", exact=True).count() == 0  # no typed name before or after a sign-in
    ana.get_by_label("Account name", exact=True).fill("Ana Ruiz")
    ana.get_by_label("Password", exact=True).fill("not her password")
    click(ana, "Sign in")
    ana.get_by_text("Wrong account name or password.").wait_for()
    shot(ana, "signin-refused")
    sign_in_as(ana, "Ana Ruiz")
    sidebar = ana.locator('[data-testid="stSidebar"]')
    assert "Mallory" not in sidebar.inner_text() and ana.get_by_label("Your name", exact=True).count() == 0
    choose(ana, "Track", "demo-waltz")
    choose(ana, "Dance", "+ new dance")
    click(ana, "Create the dance")
    ch = latest(ds.read("choreographies"))
    (cid,) = ch.loc[(ch["annotator"] == "Ana Ruiz") & (ch["track_id"] == "demo-waltz"), "choreography_id"]
    ana.get_by_text(f"{cid} - revision 1").wait_for()
    choose(ana, "CAU", "W-0-1")
    click(ana, re.compile("^Place W-0-1 at beat"))
    click(ana, "Submit for review")
    row, _ = current(ds, cid)
    assert (row["status"], row["annotator"]) == ("submitted", "Ana Ruiz")
    assert all(str(s).startswith("app-") for s in history(ds, cid)["session_id"])
    ana.get_by_text("Review & history", exact=True).click()
    settle(ana)
    ana.get_by_text("Ana Ruiz is signed in as an annotator").wait_for()
    assert ana.get_by_role("button", name="Approve").count() == 0
    shot(ana, "signin-annotator-review")

    rita = page_of(browser, f"{url}/annotate?annotator=Ana+Ruiz&track=demo-waltz&dance={cid}")
    shot(rita, "signin-page")
    sign_in_as(rita, "Rita Sol")
    assert "Ana Ruiz" not in rita.locator('[data-testid="stSidebar"]').inner_text()  # the address named Ana: no matter
    rita.get_by_text(f"{cid} - revision 2").first.wait_for()
    rita.get_by_text("Review & history", exact=True).click()
    settle(rita)
    shot(rita, "signin-reviewer-review")
    click(rita, "Approve")
    rita.get_by_text("approved").first.wait_for()
    row, _ = current(ds, cid)
    assert (row["status"], row["annotator"]) == ("approved", "Rita Sol")
    shot(rita, "signin-reviewer-approved")

    click(rita, "Sign out")
    rita.get_by_text("Signed out.").wait_for()
    assert rita.get_by_label("Account name", exact=True).count() == 1
