"""The steps lane in Chromium: two people edit dances on one track by keys, clicks and drags in the lane, with saves,
a reload, a page change, and one of them merging edits into the other's dance while she keeps editing. After every
action the lane shows what the edit rules give (a model of the dance kept here, edit by edit), the view holds the
cursor after each placement, and in the end the dataset holds each dance as its authors left it."""

from __future__ import annotations

import time

from test_browser import browser, choose, click, current, page_of, server, settle, shot  # noqa: F401 (fixtures)

from choreo.dataset import editing
from choreo.dataset.editing import StepSpec

LANE_JS = """() => {
  const L = window.__choreoLane;
  if (!L || !L.d || !L.box.isConnected) return null;
  return {cid: L.cid, steps: L.steps(), server: L.d.steps, cursor: L.cursor, queue: L.queue.length, can: L.d.can,
          view: L.view, cursor_s: L.beatTime(L.cursor), note: L.note.textContent, sel: L.sel, cau: L.d.cau};
}"""
# The client position [px] of dance beat ``b`` on the lane's ruler, or of step ``i``'s middle (or its right end).
BEAT_XY_JS = """(b) => {
  const L = window.__choreoLane, r = L.plot.getBoundingClientRect(), rows = L.rows();
  return [r.left + L.x(L.beatTime(b)), r.top + rows.ruler[0] + rows.ruler[1] / 2];
}"""
STEP_XY_JS = """([i, where]) => {
  const e = window.__choreoLane.layer.querySelector('[data-i="' + i + '"]'), r = e.getBoundingClientRect();
  return [where === 'end' ? r.right - 2 : r.left + Math.min(12, r.width / 2), r.top + r.height / 2];
}"""


def lane(page) -> dict:
    page.wait_for_function(f"() => ({LANE_JS})() !== null")
    return page.evaluate(LANE_JS)


def idle(page, cid: str) -> dict:
    """The lane once the server has acknowledged every edit (its dance and the lane's are the same)."""
    page.wait_for_function(
        "(cid) => { const L = window.__choreoLane; return L && L.d && L.cid === cid && L.d.can && !L.queue.length"
        " && JSON.stringify(L.d.steps) === JSON.stringify(L.steps()); }",
        arg=cid,
    )
    return lane(page)


def show_all(page) -> None:
    page.evaluate(
        "() => { const L = window.__choreoLane; L.box.scrollIntoView({block: 'center'}); L.setView(L.whole(), true); }"
    )
    page.wait_for_timeout(150)


class Dance:
    """The model of one dance: the edit rules applied here to each edit a person makes in the lane."""

    def __init__(self, steps):
        self.specs = tuple(StepSpec(c, int(n)) for c, n in steps)

    def do(self, op) -> None:
        self.specs = editing.apply(self.specs, op)

    def rows(self) -> list[list]:
        return [[s.cau, s.n_beats] for s in self.specs]

    def starts(self) -> list[int]:
        return [int(b) for b in editing.step_start_beats([s.n_beats for s in self.specs])]


def check(page, cid: str, model: Dance, placed: bool = False) -> dict:
    got = idle(page, cid)
    assert got["steps"] == model.rows(), f"the lane shows {got['steps']}, the edits give {model.rows()}"
    if placed:  # the view follows the cursor after each placement
        assert got["view"][0] <= got["cursor_s"] <= got["view"][1], got
    return got


def key_place(page, cid: str, model: Dance, cau: str, n: int) -> None:
    """P: the palette's CAU at the cursor; the cursor moves on to the end of the step placed."""
    op = editing.Place(cau, n, lane(page)["cursor"])
    after = editing.placed_start(model.specs, op) + n
    page.keyboard.press("p")
    model.do(op)
    assert check(page, cid, model, placed=True)["cursor"] == after


def click_beat(page, beat: int) -> None:
    show_all(page)
    page.mouse.click(*page.evaluate(BEAT_XY_JS, beat))
    page.wait_for_function("(b) => window.__choreoLane.cursor === b", arg=beat)


def drag(page, frm, to) -> None:
    page.mouse.move(*frm)
    page.mouse.down()
    page.mouse.move((frm[0] + to[0]) / 2, frm[1], steps=3)
    page.mouse.move(*to, steps=3)
    page.mouse.up()


def save_now(page, ds, cid: str) -> None:
    """Save now, until the dataset has the new revision (a click on an old copy of the button that lingers while a
    run redraws the page does nothing: press the live one, as the keys do)."""
    before = int(current(ds, cid)[0]["revision"])
    for _ in range(3):
        page.evaluate(
            "() => { const b = [...document.querySelectorAll('.st-key-btn_save button')]"
            ".filter(x => !x.disabled && x.isConnected && x.offsetParent !== null).pop(); if (b) b.click(); }"
        )
        settle(page)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            if int(current(ds, cid)[0]["revision"]) > before:
                return
            time.sleep(0.25)
    raise AssertionError(f"Save now wrote no revision of {cid}")


def open_dance(page, cid: str) -> None:
    choose(page, "Dance", cid)
    lane(page)
    page.wait_for_function("(cid) => window.__choreoLane.cid === cid && window.__choreoLane.d.can", arg=cid)


def consent(page) -> None:
    """Answer the question editing someone else's dance asks (once per tab), when it is asked."""
    yes = page.locator(".st-key-consent_yes button")
    try:
        yes.last.wait_for(timeout=4000)
    except Exception:
        return
    yes.last.click()
    settle(page)


def edits_by_ana(page, cid: str, model: Dance) -> None:
    """Keys, clicks and drags in Ana's own dance (each checked against the model)."""
    choose(page, "CAU", "W-1-1")
    page.wait_for_function("() => window.__choreoLane.d.cau === 'W-1-1'")
    page.mouse.click(5, 5)  # the keys go to the page, not a field
    for _ in range(6):
        key_place(page, cid, model, "W-1-1", 3)
    click_beat(page, 4)  # the cursor on the second W-1-1
    page.keyboard.press("n")  # N waits one beat at the cursor: before the step there
    model.do(editing.InsertNil(2))
    assert check(page, cid, model)["cursor"] == 5
    key_place(page, cid, model, "W-1-1", 3)  # fills nothing: goes in before the step at beat 5
    # drag the last step to the front (after the first wait)
    show_all(page)
    k = len(model.specs) - 1
    drag(page, page.evaluate(STEP_XY_JS, [k, "mid"]), page.evaluate(BEAT_XY_JS, 1))
    run = model.specs[k : k + 1]
    model.do(editing.Move(k, k + 1, 1))
    assert run == model.specs[1:2]
    check(page, cid, model)
    # drag the right end of step 2 two beats on: it lasts 5
    show_all(page)
    starts = model.starts()
    drag(page, page.evaluate(STEP_XY_JS, [2, "end"]), page.evaluate(BEAT_XY_JS, starts[2] + 5))
    model.do(editing.Replace(2, 3, model.specs[2].cau, 5))
    check(page, cid, model)
    # box-select steps 3-4 across the lane, Delete, then undo it and redo it
    show_all(page)
    starts = model.starts()
    a, y = page.evaluate(BEAT_XY_JS, starts[3])
    b = page.evaluate(BEAT_XY_JS, starts[5] if len(starts) > 5 else starts[4] + model.specs[4].n_beats)[0]
    drag(page, (a + 3, y), (b - 3, y))  # on the ruler under the steps: a band, not a drag of a step
    page.wait_for_function("() => JSON.stringify(window.__choreoLane.sel) === '[3,4]'")
    page.keyboard.press("Delete")
    before = model.specs
    model.do(editing.Delete(3, 5))
    check(page, cid, model)
    page.keyboard.press("Control+z")
    model.specs = before
    check(page, cid, model)
    page.keyboard.press("Control+Shift+z")
    model.do(editing.Delete(3, 5))
    check(page, cid, model)


def test_two_people_edit_in_the_lane_with_a_merge_reload_and_page_change(server, browser):  # noqa: F811
    url, ds = server
    ana = page_of(browser, f"{url}/annotate?annotator=Ana&track=demo-waltz")
    choose(ana, "Dance", "+ new dance")
    click(ana, "Create the dance")
    a_id = "DANCE_W_demo-waltz_Ana"
    ana.get_by_text(f"{a_id} - revision 1").wait_for()
    open_dance(ana, a_id)
    a = Dance(lane(ana)["steps"])
    assert a.rows() == [["NIL", 1]] and lane(ana)["cursor"] == 1  # a new dance: one wait, the cursor after it
    edits_by_ana(ana, a_id, a)
    save_now(ana, ds, a_id)
    assert current(ds, a_id)[1] == [s.cau for s in a.specs]
    shot(ana, "lane-ana")

    # Ben builds his own dance on the same track, then merges five edits into Ana's and saves them
    ben = page_of(browser, f"{url}/annotate?annotator=Ben&track=demo-waltz")
    choose(ben, "Dance", "+ new dance")
    click(ben, "Create the dance")
    b_id = "DANCE_W_demo-waltz_Ben"
    ben.get_by_text(f"{b_id} - revision 1").wait_for()
    open_dance(ben, b_id)
    b = Dance(lane(ben)["steps"])
    choose(ben, "CAU", "W-0-1")
    ben.wait_for_function("() => window.__choreoLane.d.cau === 'W-0-1'")
    ben.mouse.click(5, 5)
    for _ in range(7):
        key_place(ben, b_id, b, "W-0-1", 6)
    click_beat(ben, 7)
    ben.keyboard.press("0")  # 0 is N too
    b.do(editing.InsertNil(2))
    check(ben, b_id, b)
    ben.keyboard.press("ArrowRight")
    ben.keyboard.press("ArrowRight")
    ben.wait_for_function("() => window.__choreoLane.cursor === 10")
    key_place(ben, b_id, b, "W-0-1", 6)
    save_now(ben, ds, b_id)
    assert current(ds, b_id)[1] == [s.cau for s in b.specs]

    open_dance(ben, a_id)
    merged = Dance(lane(ben)["steps"])
    assert merged.rows() == a.rows()  # Ben sees Ana's saved revision
    choose(ben, "CAU", "W-4-1")
    ben.wait_for_function("() => window.__choreoLane.d.cau === 'W-4-1'")
    ben.mouse.click(5, 5)
    end = sum(s.n_beats for s in merged.specs)
    click_beat(ben, end)
    ben.keyboard.press("p")
    consent(ben)  # editing Ana's draft asks Ben first; the edit waits for the answer
    if idle(ben, a_id)["steps"] != Dance(merged.rows()).rows() + [["W-4-1", 3]]:
        click_beat(ben, end)
        ben.keyboard.press("p")
    merged.do(editing.Place("W-4-1", 3, end))
    check(ben, a_id, merged, placed=True)
    for _ in range(4):
        key_place(ben, a_id, merged, "W-4-1", 3)
    save_now(ben, ds, a_id)
    assert current(ds, a_id)[1] == [s.cau for s in merged.specs]

    # Ana has nothing unsaved: her next edit goes onto Ben's revision, not the one her tab showed
    ana.bring_to_front()
    ana.mouse.click(5, 5)
    at = lane(ana)["cursor"]
    ana.keyboard.press("p")
    merged.do(editing.Place("W-1-1", 3, at))
    check(ana, a_id, merged)
    assert current(ds, a_id)[0]["annotator"] == "Ben"  # (her edit is in her working copy until she saves)
    key_place(ana, a_id, merged, "W-1-1", 3)

    ana.reload()  # her unsaved edits come back from her working copy
    settle(ana)
    open_dance(ana, a_id)
    check(ana, a_id, merged)
    choose(ana, "CAU", "W-1-1")  # a new session: the palette starts again at its first CAU
    ana.wait_for_function("() => window.__choreoLane.d.cau === 'W-1-1'")
    ana.mouse.click(5, 5)
    key_place(ana, a_id, merged, "W-1-1", 3)
    ana.get_by_role("link", name="Library").first.click()  # another page and back
    settle(ana)
    ana.get_by_role("link", name="Annotate").first.click()
    settle(ana)
    open_dance(ana, a_id)
    check(ana, a_id, merged)
    ana.mouse.click(5, 5)
    click_beat(ana, 3)
    ana.keyboard.press("n")
    merged.do(editing.InsertNil(1))
    check(ana, a_id, merged)
    save_now(ana, ds, a_id)
    row, cau = current(ds, a_id)
    assert cau == [s.cau for s in merged.specs] and row["annotator"] == "Ana"
    assert current(ds, b_id)[1] == [s.cau for s in b.specs]  # Ben's own dance as he left it
    shot(ana, "lane-after-merge")
    ana.context.close()
    ben.context.close()
