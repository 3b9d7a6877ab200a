"""The suggestion strip in Chromium: two choreographers build their dances on one track mostly by keys 1-9 and the
continuation (Shift+1-9), with a save, a page change and a reload in between."""

from __future__ import annotations

import re
import time

import numpy as np
from test_browser import browser, current, page_of, seen, server, settle, shot  # noqa: F401 (fixtures)

SPAN = 200  # the demo's music is 60 beats; 20 steps are more, so the span is set past it


# While a run redraws the page an old copy of a button can linger beside the new one: read the live one, as the keys
# press it (annotator/player.py).
STRIP_JS = """(prefix) => {
  const out = [];
  for (let i = 0; i < 9; i++) {
    const b = [...document.querySelectorAll('.st-key-' + prefix + i + ' button')]
      .filter(x => x.isConnected && x.offsetParent !== null).pop();
    if (!b) break;
    const col = b.closest('[data-testid="stColumn"]');
    const cap = col && col.querySelector('[data-testid="stCaptionContainer"]');
    out.push([b.innerText.trim(), cap ? cap.innerText.trim() : '']);
  }
  return out;
}"""


def strip(page) -> list[tuple[str, int]]:
    """The strip as shown: (CAU, beats) per key, from each button and the caption under it."""
    return [
        (label.split("·", 1)[1].strip(), int(re.match(r"(\d+) b", cap).group(1)))
        for label, cap in page.evaluate(STRIP_JS, "sugg_")
    ]


def continuation(page) -> list[str]:
    # the continuation's buttons are cont_1 ... cont_9
    got = page.evaluate(STRIP_JS.replace("i = 0; i < 9", "i = 1; i < 10"), "cont_")
    return [label.split(maxsplit=1)[1].strip() for label, _ in got]


# The steps lane's view holds x [s] (the beat cursor when x is None).
IN_VIEW_JS = """(x) => {
  const L = window.__choreoLane;
  if (!L || !L.d || !L.view || !L.box.isConnected) return false;
  const at = x === null ? L.beatTime(L.cursor) : x;
  return at >= L.view[0] && at <= L.view[1];
}"""


class Person:
    def __init__(self, browser, url: str, ds, who: str, rng):  # noqa: F811
        self.ds, self.who, self.rng = ds, who, rng
        self.page = page_of(browser, f"{url}/annotate?annotator={who}&track=demo-waltz")
        self.page.get_by_text("Dance", exact=True).first.wait_for()
        box = self.page.locator('[data-testid="stSelectbox"]').filter(has=self.page.get_by_text("Dance", exact=True))
        box.first.locator("input").click()
        self.page.get_by_role("option").filter(has_text="+ new dance").first.click()
        settle(self.page)
        self.page.get_by_role("button", name="Create the dance").click()
        settle(self.page)
        self.cid = f"DANCE_W_demo-waltz_{who}"
        self.page.get_by_text(f"{self.cid} - revision 1").wait_for()
        self.steps = [c for c in seen(ds, self.cid, who)]  # a new dance opens with one wait
        self.beats = 1
        self.span()

    def span(self) -> None:
        field = self.page.get_by_label("Span ends at beat", exact=True)
        field.fill(str(SPAN))
        field.press("Enter")
        settle(self.page)
        self.page.get_by_text(f"span to dance beat {SPAN}").first.wait_for()

    def keys_ready(self) -> None:
        self.page.get_by_role("heading", name="Annotate").first.click()  # focus off any field
        self.page.wait_for_function("() => window.__choreoKeys === true")
        self.page.wait_for_selector(".st-key-sugg_0 button:not([disabled])")

    def place(self, n_steps: int) -> None:
        done = 0
        while done < n_steps:
            self.keys_ready()
            s = strip(self.page)
            assert s, "the strip offers nothing"
            for cau, n in s:
                assert cau.startswith("W-") or cau in ("NIL", "HOLD"), f"{cau} is not a Waltz CAU"
                assert self.beats + n <= SPAN, f"{cau} ({n} beats) overruns the span"
            cont = continuation(self.page)
            if cont and self.rng.random() < 0.3 and n_steps - done >= 2:
                k = int(self.rng.integers(2, min(len(cont), n_steps - done, 5) + 1))
                self.page.keyboard.press(f"Shift+Digit{k}")
                settle(self.page)
                self.page.get_by_text(f"accepted {k} suggested steps").first.wait_for()
                self.steps += cont[:k]
                done += k
            else:
                i = int(self.rng.integers(0, len(s)))
                cau, n = s[i]
                self.page.keyboard.press(str(i + 1))
                settle(self.page)
                # the step went in at the beat the strip stood at: the dance's end
                self.page.get_by_text(f"place {cau} ({n} beats) at beat {self.beats}").first.wait_for()
                self.steps.append(cau)
                done += 1
            assert seen(self.ds, self.cid, self.who) == self.steps
            self.page.wait_for_function(IN_VIEW_JS, arg=None)  # the view follows the cursor past the first screen
            total = int(self.page.get_by_label("At dance beat", exact=True).input_value())
            self.beats = total  # the cursor moved after the placed steps

    def save(self) -> None:
        """Save now, until the dataset has the new revision: while a run redraws the page an old copy of the button
        can linger beside the new one, and a click on it does nothing (press the live one, as the keys do)."""
        before = int(current(self.ds, self.cid)[0]["revision"])
        for _ in range(3):
            self.page.evaluate(
                "() => { const b = [...document.querySelectorAll('.st-key-btn_save button')]"
                ".filter(x => !x.disabled && x.isConnected && x.offsetParent !== null).pop(); if (b) b.click(); }"
            )
            settle(self.page)
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                if int(current(self.ds, self.cid)[0]["revision"]) > before:
                    return
                time.sleep(0.25)
        raise AssertionError(f"{self.who}: Save now wrote no revision of {self.cid}")


def test_two_choreographers_place_by_the_strips_keys(server, browser):  # noqa: F811
    url, ds = server
    rng = np.random.default_rng(3)
    ana = Person(browser, url, ds, "Strip-Ana", rng)
    ben = Person(browser, url, ds, "Strip-Ben", rng)
    ana.place(7)
    ben.place(7)
    ana.save()
    assert current(ds, ana.cid)[1] == ana.steps and current(ds, ana.cid)[0]["annotator"] == "Strip-Ana"
    shot(ana.page, "annotate-strip")
    # a page change and back: the same dance, its span and cursor as they were
    ana.page.get_by_role("link", name="Tracks").first.click()
    settle(ana.page)
    ana.page.get_by_role("link", name="Annotate").first.click()
    settle(ana.page)
    ana.page.get_by_text(f"{ana.cid} - revision 2").first.wait_for()
    ana.page.get_by_text(f"span to dance beat {SPAN}").first.wait_for()
    ana.place(7)
    ben.place(6)
    # Ben reloads: a new session, his unsaved edits restored from his working copy
    ben.page.reload()
    settle(ben.page)
    ben.page.get_by_text("restored your").first.wait_for()
    ben.span()
    ben.place(7)
    ana.place(6)
    # Playing from the dance's start while the view shows its end: the view turns to the playhead
    box = ana.page.locator('[data-testid="stSelectbox"]').filter(has=ana.page.get_by_text("Play from", exact=True))
    box.first.locator("input").click()
    ana.page.get_by_role("option").filter(has_text="dance start").first.click()
    settle(ana.page)
    assert not ana.page.evaluate(IN_VIEW_JS, 1.0)
    ana.page.evaluate("(() => { const a = document.querySelector('audio'); a.muted = true; return a.play(); })()")
    ana.page.wait_for_timeout(1500)
    t = ana.page.evaluate("document.querySelector('audio').currentTime")
    assert t > 0.5 and ana.page.evaluate(IN_VIEW_JS, t)
    ana.page.evaluate("document.querySelector('audio').pause()")
    for p in (ana, ben):
        p.save()
        row, steps = current(ds, p.cid)
        assert steps == p.steps and row["annotator"] == p.who
        assert len(p.steps) == 1 + 20
    ana.page.context.close()
    ben.page.context.close()
