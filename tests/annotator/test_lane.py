"""The steps lane's edits: the browser's copy of the edit rules (annotator/assets/lane.js, run in Node) gives the same
dance as the server's (:mod:`choreo.dataset.editing` through :func:`choreo.annotator.lane.lane_op`) on random dances
and edits, refuses the same ones, and an edit made on a dance that changed meanwhile applies only where its steps
still are."""

from __future__ import annotations

import json
import os
import random
import shutil
import subprocess
from pathlib import Path

import pytest

from choreo.annotator.lane import lane_op
from choreo.dataset import editing
from choreo.dataset.editing import EditError, StepSpec

LANE_JS = Path(__file__).resolve().parents[2] / "annotator" / "assets" / "lane.js"
NODE = shutil.which("node")
CAUS = [("W-1", 3), ("W-2", 6), ("W-3", 3), ("C-0-1", 8), ("C-1-1", 4)]


def _node():
    if NODE is None:
        if os.environ.get("CI") == "true":
            pytest.fail("Node.js is needed for the steps lane's tests (apt-get install -y nodejs)")
        pytest.skip("no Node.js")
    return NODE


def _random_dance(rng: random.Random) -> list[list]:
    out = []
    for _ in range(rng.randint(0, 9)):
        cau, n = rng.choice(CAUS + [("NIL", 1)] * 2)
        out.append([cau, n if cau != "NIL" else 1])
    return out


def _random_op(rng: random.Random, steps: list[list]) -> dict:
    starts = [sum(n for _, n in steps[:i]) for i in range(len(steps))]
    total = sum(n for _, n in steps)
    kind = rng.choice(["place", "place", "nil", "delete", "move", "resize"])
    if kind == "place":
        cau, n = rng.choice(CAUS + [("NIL", 1), ("NIL", 2), ("W-9", 0)])
        return {"kind": "place", "cau": cau, "n": n, "beat": rng.randint(-1, total + 4)}
    if kind == "nil":
        return {"kind": "nil", "beat": rng.randint(0, total + 2)}
    if not steps:
        return {"kind": kind, "beat": 0, "steps": [["W-1", 3]], "to_beat": 0}
    lo = rng.randrange(len(steps))
    hi = min(len(steps), lo + rng.randint(1, 3))
    run = [list(s) for s in steps[lo:hi]]
    beat = starts[lo] + (rng.random() < 0.15)  # now and then a beat no step starts at: refused
    if kind == "delete":
        return {"kind": "delete", "beat": beat, "steps": run}
    if kind == "move":
        return {"kind": "move", "beat": beat, "steps": run, "to_beat": rng.choice(starts + [total, total + 1])}
    cau, n = steps[lo]
    return {"kind": "resize", "beat": beat, "cau": cau, "n": n, "to_n": rng.randint(0, 9)}


def _server(steps: list[list], op: dict):
    specs = tuple(StepSpec(c, n) for c, n in steps)
    try:
        return [[s.cau, s.n_beats] for s in editing.apply(specs, lane_op(specs, op))]
    except EditError:
        return None


RUNNER = """
import * as lane from %s;
const cases = JSON.parse(require('fs').readFileSync(0, 'utf8'));
const out = cases.map(([steps, op]) => {
  try { return lane.applyOp(steps, op); } catch (err) { if (err instanceof lane.EditError) return null; throw err; }
});
process.stdout.write(JSON.stringify(out));
"""


def _browser(cases: list) -> list:
    # Node loads the lane's module as it is shipped (an ES module), through a CommonJS runner: ``require`` reads stdin.
    code = "const {createRequire} = await import('module'); const require = createRequire(import.meta.url);\n"
    code += RUNNER % json.dumps(LANE_JS.as_uri())
    got = subprocess.run(
        [_node(), "--input-type=module", "-e", code],
        input=json.dumps(cases),
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return json.loads(got.stdout)


def test_the_browser_applies_every_edit_as_the_server_does():
    rng = random.Random(7)
    cases = []
    for _ in range(3000):
        steps = _random_dance(rng)
        cases.append((steps, _random_op(rng, steps)))
    got = _browser(cases)
    want = [_server(steps, op) for steps, op in cases]
    refused = sum(w is None for w in want)
    assert 300 < refused < 2700, "the cases must hold both edits that apply and edits that are refused"
    bad = [(c, g, w) for c, g, w in zip(cases, got, want) if g != w]
    assert not bad, f"{len(bad)} of {len(cases)} differ, e.g. {bad[:3]}"


def test_an_edit_on_a_changed_dance_applies_only_where_its_steps_still_are():
    mine = (StepSpec("W-1", 3), StepSpec("W-2", 6), StepSpec("W-3", 3))
    drag = {"kind": "move", "beat": 3, "steps": [["W-2", 6]], "to_beat": 0}
    assert lane_op(mine, drag) == editing.Move(1, 2, 0)
    # another person's revision put a wait first: W-2 now starts at beat 4, and the drag names beat 3
    theirs = (StepSpec("NIL", 1),) + mine
    with pytest.raises(EditError, match="no longer there"):
        lane_op(theirs, drag)
    # a placement is by beat: it lands at the beat shown whatever came before
    assert lane_op(theirs, {"kind": "place", "cau": "W-1", "n": 3, "beat": 13}) == editing.Place("W-1", 3, 13)
    with pytest.raises(EditError, match="malformed"):
        lane_op(mine, {"kind": "delete", "beat": "x", "steps": [["W-1", 3]]})
    for bad in (10**9, -1, 1.5, float("nan"), True, "3"):  # a crafted message is refused before anything is built
        with pytest.raises(EditError, match="malformed"):
            lane_op(mine, {"kind": "place", "cau": "W-1", "n": 3, "beat": bad})
    with pytest.raises(EditError, match="unknown kind"):
        lane_op(mine, {"kind": "explode"})
