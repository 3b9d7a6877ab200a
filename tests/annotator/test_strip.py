"""The suggestion strip: its context (which steps count, where the span ends), and in the app, two choreographers
building dances on one track mostly by its keys, across saves, a page change and a reload."""

from __future__ import annotations

import re
import sys

import numpy as np
import pytest
from streamlit.testing.v1 import AppTest
from test_app import cur, new_waltz, ok, open_app

from choreo.annotator.suggestions import context
from choreo.dataset.editing import StepSpec

HELP = re.compile(r"key (\d): place (\S+) \((\d+) beats\) at dance beat (\d+)")


def spec(cau: str, n: int) -> StepSpec:
    return StepSpec(cau=cau, n_beats=n)


def test_the_context_takes_the_steps_before_the_cursor_and_the_span_left():
    specs = [spec("NIL", 1), spec("NIL", 1), spec("W-1-1", 3), spec("W-2-1", 3), spec("W-3-1", 6)]
    # a cursor inside W-2-1 (dance beats 5..7) stands at its start; the opening waits are not steps of the dance
    ctx, at = context("W", specs, 6, 10, None, 60, None)
    assert at == 5 and ctx.cursor_beat == 15
    assert [(s.cau, s.start_beat, s.n_beats) for s in ctx.steps] == [("W-1-1", 12, 3)]
    assert ctx.end_beat == 60 - 9  # the music's 60 grid beats, less the 9 beats a placement pushes back
    # a span's end, in dance beats, wins over the music's end
    ctx, _ = context("W", specs, 6, 10, 30, 60, None)
    assert ctx.end_beat == 10 + 30 - 9
    # past the end: the waits the placement adds are in the context
    ctx, at = context("W", specs, 16, 0, None, None, None)
    assert at == 16 and ctx.end_beat is None
    assert [s.cau for s in ctx.steps] == ["W-1-1", "W-2-1", "W-3-1", "NIL", "NIL"]
    assert [s.start_beat for s in ctx.steps[-2:]] == [14, 15]
    # a span already full offers nothing, but is no error
    ctx, _ = context("W", specs, 14, 0, 12, None, None)
    assert ctx.end_beat == ctx.cursor_beat == 14


def strip_of(at: AppTest) -> list[tuple[str, int, int]]:
    """The strip as shown: (CAU, beats, dance beat it goes to) per key 1-9, read from each button's tooltip."""
    out = []
    for i in range(9):
        b = [x for x in at.button if x.key == f"sugg_{i}"]
        if not b:
            break
        m = HELP.search(b[0].help)
        assert m and int(m.group(1)) == i + 1, b[0].help
        out.append((m.group(2), int(m.group(3)), int(m.group(4))))
    return out


def continuation_of(at: AppTest) -> list[str]:
    return [b.label.split(maxsplit=1)[1] for k in range(1, 10) for b in at.button if b.key == f"cont_{k}"]


def span_end(at: AppTest) -> int:
    (c,) = [c.value for c in at.caption if "span to dance beat" in c.value]
    return int(re.search(r"span to dance beat (\d+)", c).group(1))


class Choreographer:
    """One person in the app, placing steps by the strip's keys and remembering what each placed, at which beat."""

    def __init__(self, at: AppTest, who: str, rng: np.random.Generator, prefix: str):
        self.at, self.who, self.rng, self.prefix = at, who, rng, prefix
        self.cid = at.selectbox(key="dance").value
        self.placed: list[tuple[str, int]] = []  # (CAU, beats) in order
        self.start = [(s.cau, s.n_beats) for s in cur(at_ds(at), self.cid)[1]]
        self.long_span()

    def long_span(self) -> None:
        """The demo's music is 60 beats long, 20 steps are more: the span is set past it (the field allows that)."""
        self.at.number_input(key="strip_end").set_value(200).run()

    @property
    def beats(self) -> int:
        return sum(n for _, n in self.start + self.placed)

    def check_strip(self) -> list[tuple[str, int, int]]:
        s = strip_of(self.at)
        assert s, ("the strip offers nothing", [c.value for c in self.at.caption], [e.value for e in self.at.error])
        end = span_end(self.at)
        for cau, n, b in s:
            assert cau.startswith(self.prefix) or cau in ("NIL", "HOLD"), f"{cau} is not of this dance type"
            assert b == self.beats, f"the strip places at beat {b}, the dance ends at {self.beats}"
            assert b + n <= end, f"{cau} ({n} beats) does not fit before the span's end {end}"
        assert len({c for c, _, _ in s}) == len(s)  # each CAU once
        return s

    def place(self, n_steps: int) -> None:
        """Place ``n_steps`` steps: mostly strip keys, sometimes a prefix of the continuation."""
        done = 0
        while done < n_steps:
            s = self.check_strip()
            cont = continuation_of(self.at)
            if cont and self.rng.random() < 0.3:
                k = int(self.rng.integers(1, min(len(cont), n_steps - done) + 1))
                helps = [b.help for b in self.at.button if b.key == f"cont_{k}"]
                assert f"first {k} step" in helps[0]
                beats_before = self.beats
                ok(self.at.button(key=f"cont_{k}").click().run())
                # the k steps went in after the dance's end, in the continuation's order
                got = [(x.cau, x.n_beats) for x in cur_or_kept(self.at, self.cid, self.who)]
                new = got[len(self.start) + len(self.placed) :]
                assert [c for c, _ in new] == cont[:k]
                assert sum(n for _, n in self.start + self.placed) == beats_before
                self.placed += new
                done += k
            else:
                i = int(self.rng.integers(0, len(s)))
                ok(self.at.button(key=f"sugg_{i}").click().run())
                self.placed.append((s[i][0], s[i][1]))
                done += 1
            assert self.at.number_input(key="at_beat").value == self.beats  # the cursor moved after the step

    def steps_now(self) -> list[tuple[str, int]]:
        return [(x.cau, x.n_beats) for x in cur_or_kept(self.at, self.cid, self.who)]


def at_ds(at: AppTest):
    from choreo.dataset.store import Dataset

    return Dataset.open(sys.argv[-1])


def cur_or_kept(at: AppTest, cid: str, who: str):
    from choreo.dataset.annotation import read_working_copy

    ds = at_ds(at)
    wc = read_working_copy(ds, cid, who)
    return wc.specs if wc is not None else cur(ds, cid)[1]


def test_two_choreographers_build_their_dances_by_the_strip(demo, monkeypatch):
    """Ana and Ben, each on a new Waltz dance of the same track, 20 steps each by keys 1-9 and the continuation, with
    saves, a page change and a reload in between: every step lands in its author's dance, at the beat the strip
    showed, and the strip never offers another type's CAU or one that overruns the span."""
    rng = np.random.default_rng(7)
    ana = Choreographer(new_waltz(demo, monkeypatch, "Ana"), "Ana", rng, "W-")
    ben = Choreographer(new_waltz(demo, monkeypatch, "Ben"), "Ben", rng, "W-")
    assert ana.cid != ben.cid
    ana.place(6)
    ben.place(6)
    ok(ana.at.button(key="btn_save").click().run())  # Save now: the burst is a revision
    assert cur(demo, ana.cid)[0]["annotator"] == "Ana"
    for page in ("screens/tracks.py", "screens/annotate.py"):  # a page change: the strip comes back where it was
        ok(ana.at.switch_page(page).run())
    assert ana.at.selectbox(key="dance").value == ana.cid
    ana.place(7)
    ben.place(7)
    # Ben reloads: a new session on the same dance, his kept edits restored
    monkeypatch.setattr(sys, "argv", ["app.py", str(demo.root)])
    ben.at = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Ben")
    ben.at.selectbox(key="track").select("demo-waltz").run()
    ok(ben.at.selectbox(key="dance").select(ben.cid).run())
    ben.at.number_input(key="at_beat").set_value(ben.beats).run()
    ben.long_span()
    ben.place(7)
    ana.place(7)
    for p in (ana, ben):
        if p.at.button(key="btn_save").label.startswith("Save now"):
            ok(p.at.button(key="btn_save").click().run())
        assert len(p.placed) == 20
        row, specs = cur(demo, p.cid)
        assert row["annotator"] == p.who
        assert [(s.cau, s.n_beats) for s in specs] == p.start + p.placed


def test_the_strip_follows_undo_and_the_span(demo, monkeypatch):
    at = new_waltz(demo, monkeypatch, "Ana")
    before = strip_of(at)
    ok(at.button(key="sugg_0").click().run())
    after = strip_of(at)
    assert after[0][2] == before[0][2] + before[0][1]  # the strip moved to the placed step's end
    ok(at.button(key="btn_undo").click().run())
    assert strip_of(at) == before  # undo: the strip at the cursor it went back to
    cursor = before[0][2]
    at.number_input(key="strip_end").set_value(cursor + 3).run()
    short = strip_of(at)
    assert short and all(n <= 3 for _, n, _ in short)
    at.number_input(key="strip_end").set_value(cursor).run()
    assert not strip_of(at) and any("fits before the span's end" in c.value for c in at.caption)


def test_a_chacha_dance_gets_chacha_suggestions(demo, monkeypatch):
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Ana")
    at.selectbox(key="track").select("demo-chacha").run()
    at.selectbox(key="dance").select("+ new dance").run()
    ok(at.button(key="create_dance").click().run())
    s = strip_of(at)
    assert s and all(c.startswith("C-") or c in ("NIL", "HOLD") for c, _, _ in s)


@pytest.mark.slow
def test_a_trained_run_suggests_from_the_steps_and_the_music(demo, monkeypatch, tmp_path):
    """With a ChoreoNet run chosen, the strip's source is the model (it reads the music at the cursor), and its
    keys place as the grammar's do."""
    import subprocess

    from choreo.dataset.music.pipeline import run_features

    run_features(demo, ["demo-waltz"], workers=1)
    run_dir = tmp_path / "runs" / "cn"
    subprocess.run(
        [sys.executable, "-m", "choreo", "train", "cau", str(demo.root), "--model", "choreonet", "--epochs", "1"]
        + ["-o", str(run_dir), "--heldout", "0"],
        check=True,
        capture_output=True,
    )
    monkeypatch.setenv("CHOREO_RUNS", str(tmp_path / "runs"))
    at = new_waltz(demo, monkeypatch, "Bea")
    cid = at.selectbox(key="dance").value
    grammar = strip_of(at)
    at.selectbox(key="strip_run").select(str(run_dir)).run()
    s = strip_of(at)
    sources = [b.help for b in at.button if b.key and b.key.startswith("sugg_")]
    assert s and all(c.startswith("W-") or c in ("NIL", "HOLD") for c, _, _ in s)
    assert any(", model" in h for h in sources), sources
    assert any("cn (choreonet)" in c.value for c in at.caption)
    ok(at.button(key="sugg_0").click().run())
    assert [(x.cau, x.n_beats) for x in cur_or_kept(at, cid, "Bea")][-1] == (s[0][0], s[0][1])
    at.selectbox(key="strip_run").select("the dance type's grammar (n-gram)").run()
    assert strip_of(at)[0][2] == grammar[0][2] + s[0][1]  # back to the grammar, at the cursor after the step


def test_a_tab_with_nothing_unsaved_edits_the_newest_revision(demo, monkeypatch):
    """Ana saved and holds nothing unsaved; Ben saves her dance after her; Ana's next key goes onto Ben's revision,
    with no conflict (a click reruns only the Edit fragment, which used to keep the revision it showed)."""
    ana = new_waltz(demo, monkeypatch, "Ana")
    cid = ana.selectbox(key="dance").value
    ok(ana.button(key="sugg_0").click().run())
    ok(ana.button(key="btn_save").click().run())  # Save now: revision 2, nothing unsaved
    ben = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Ben")
    ben.selectbox(key="track").select("demo-waltz").run()
    ok(ben.selectbox(key="dance").select(cid).run())
    ok(ben.button(key="sugg_1").click().run())  # someone else's dance: asked first
    ok(ben.button(key="consent_yes").click().run())
    ok(ben.button(key="btn_save").click().run())
    ben_row, ben_specs = cur(demo, cid)
    assert ben_row["annotator"] == "Ben" and int(ben_row["revision"]) == 3
    ok(ana.button(key="btn_place").click().run())
    assert not [b for b in ana.button if b.key and b.key.startswith("conflict")], "a conflict where none was due"
    ok(ana.button(key="btn_save").click().run())
    row, specs = cur(demo, cid)
    assert int(row["revision"]) == 4 and row["annotator"] == "Ana"
    # Ana's step went in at her cursor (where her revision ended), before Ben's step: both kept
    assert [s.cau for s in specs] == [s.cau for s in ben_specs[:-1]] + [specs[-2].cau, ben_specs[-1].cau]


def test_n_waits_one_beat_at_the_cursor(demo, monkeypatch):
    at = new_waltz(demo, monkeypatch, "Ana")
    cid = at.selectbox(key="dance").value
    for i in range(3):
        ok(at.button(key="sugg_0").click().run())
    steps = [(x.cau, x.n_beats) for x in cur_or_kept(at, cid, "Ana")]
    b2 = sum(n for _, n in steps[:2])  # the start of step 2
    at.number_input(key="at_beat").set_value(b2 + 1).run()  # inside step 2
    ok(at.button(key="btn_nil").click().run())
    got = [(x.cau, x.n_beats) for x in cur_or_kept(at, cid, "Ana")]
    assert got == steps[:2] + [("NIL", 1)] + steps[2:]  # before the step at the cursor, not at the dance's start
    assert at.number_input(key="at_beat").value == b2 + 1  # on that step again, after the wait
