"""Step-list editing: each operation on a case table, invariants under random edits, undo/redo, rebase, diffs,
warnings."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from choreo.dataset.choreography import StepSpec as S
from choreo.dataset.editing import (
    Delete,
    Duplicate,
    EditError,
    History,
    Insert,
    InsertNil,
    Library,
    Move,
    Place,
    Replace,
    apply,
    check_sequence,
    describe,
    diff,
    rebase,
)
from choreo.dataset.music.placement import dance_beat_times
from choreo.dataset.timebase import step_start_beats

A, B, C, N = S("W-1-1", 3), S("W-2-1", 3), S("W-0-1", 6), S("NIL", 1)


def seq(text: str) -> tuple:
    return tuple({"A": A, "B": B, "C": C, "N": N}[c] for c in text)


@pytest.mark.parametrize(
    "before, op, after",
    [
        ("NNNN", Place("W-1-1", 3, 0), "AN"),  # fills the wait under its beats
        ("NNNN", Place("W-1-1", 3, 1), "NA"),
        (
            "AB",
            Place("W-0-1", 6, 4),
            "CAB"[0:0] + "ACB",
        ),  # beat 4 is inside B's beats [3, 6): snaps to B's start, goes in before it
        ("AB", Place("W-0-1", 6, 3), "ACB"),
        ("AB", Place("W-2-1", 3, 6), "ABB"),  # at the end: appended
        ("AB", Place("W-2-1", 3, 8), "ABNNB"),  # past the end: NIL waits pad up to it
        ("ANNB", Place("W-0-1", 6, 3), "ACNNB"),  # the wait is too short for 6 beats: inserted, nothing overwritten
        ("AB", Insert(1, "W-0-1", 6), "ACB"),
        ("AB", Insert(2, "W-0-1", 6), "ABC"),
        ("ABA", Replace(1, 2, "W-0-1", 6), "ACA"),
        ("ABA", Replace(0, 2, "W-0-1", 6), "CA"),
        ("ABC", Delete(1, 3), "A"),
        ("ABC", Move(0, 1, 3), "BCA"),
        ("ABC", Move(2, 3, 0), "CAB"),
        ("ABCN", Move(1, 3, 4), "ANBC"),
        ("AB", Duplicate(0, 2), "ABAB"),
        ("AB", InsertNil(1), "ANB"),
        ("AB", InsertNil(0, 2), "NNAB"),
    ],
)
def test_operations(before, op, after):
    assert apply(seq(before), op) == seq(after)
    assert describe(op)


@pytest.mark.parametrize(
    "specs, op, match",
    [
        ("AB", Delete(1, 5), "not a run"),
        ("AB", Delete(1, 1), "not a run"),
        ("AB", Move(0, 1, 1), "leaves them where they are"),
        ("AB", Insert(3, "W-1-1", 3), "outside"),
        ("AB", Insert(0, "NIL", 2), "exactly one beat"),
        ("AB", Insert(0, "W-1-1", 0), "at least 1 beat"),
        ("AB", Place("W-1-1", 3, -1), "count from 0"),
        ("AB", InsertNil(0, 0), "at least one"),
    ],
)
def test_bad_edits_are_refused(specs, op, match):
    with pytest.raises(EditError, match=match):
        apply(seq(specs), op)


def ops_strategy():
    cau = st.sampled_from([("W-1-1", 3), ("W-0-1", 6), ("NIL", 1)])
    i = st.integers(0, 12)
    return st.one_of(
        st.builds(lambda c, b: Place(c[0], c[1], b), cau, st.integers(0, 40)),
        st.builds(lambda c, k: Insert(k, c[0], c[1]), cau, i),
        st.builds(lambda c, a, n: Replace(a, a + n, c[0], c[1]), cau, i, st.integers(1, 3)),
        st.builds(lambda a, n: Delete(a, a + n), i, st.integers(1, 3)),
        st.builds(lambda a, n, to: Move(a, a + n, to), i, st.integers(1, 3), i),
        st.builds(lambda a, n: Duplicate(a, a + n), i, st.integers(1, 3)),
        st.builds(lambda k, n: InsertNil(k, n), i, st.integers(1, 3)),
    )


@settings(max_examples=200, deadline=None)
@given(st.lists(ops_strategy(), max_size=25))
def test_random_edits_keep_a_valid_dance_and_undo_all_the_way_back(ops):
    h = History.start(seq("NNNN"))
    for op in ops:
        try:
            h = h.do(op)
        except EditError:
            continue
        s = h.present
        assert all(x.n_beats >= 1 for x in s) and all(x.n_beats == 1 for x in s if x.cau == "NIL")
        starts = step_start_beats([x.n_beats for x in s])
        assert list(starts) == list(np.cumsum([0] + [x.n_beats for x in s])[:-1])
    states = []
    while h.can_undo:
        states.append(h.present)
        h = h.undo()
    assert h.present == seq("NNNN")
    for s in reversed(states):
        h = h.redo()
        assert h.present == s


def test_history_redo_is_dropped_by_a_new_edit_and_dirty_follows_the_save():
    h = History.start(seq("AB"))
    assert not h.dirty and not h.can_undo
    h = h.do(Delete(0, 1)).do(InsertNil(0))
    assert h.dirty and h.undo_label == "insert 1 NIL at step 0"
    h = h.mark_saved()
    assert not h.dirty and h.pending_ops() == ()
    h = h.undo()
    assert h.dirty and h.redo_label == "insert 1 NIL at step 0" and h.pending_ops() is None
    h = h.do(Duplicate(0, 1))
    assert not h.can_redo and h.present == seq("BB")
    with pytest.raises(EditError, match="nothing to redo"):
        h.redo()


def test_rebase_replays_what_applies_and_reports_the_rest():
    theirs = seq("ABC")
    mine = [InsertNil(0), Delete(5, 6), Duplicate(1, 2)]
    r = rebase(theirs, mine)
    assert r.specs == seq("NAABC")
    assert [op for op, _ in r.skipped] == [Delete(5, 6)]
    assert "not a run" in r.skipped[0][1]


def test_diff_names_what_changed():
    assert diff(seq("ABC"), seq("ABC")) == []
    assert diff(seq("ABA"), seq("ACA")) == ["replaced W-2-1(3) by W-0-1(6) at step 1"]
    assert diff(seq("AB"), seq("ANB")) == ["inserted NIL(1) at step 1"]
    assert diff(seq("ABC"), seq("A")) == ["deleted W-2-1(3) W-0-1(6) at steps 1-2"]


def test_dance_beat_times_extend_past_the_grid():
    t = np.array([1.0, 1.5, 2.0, 2.5])
    assert np.allclose(dance_beat_times(t, 1, 4), [1.5, 2.0, 2.5, 3.0, 3.5])
    with pytest.raises(ValueError, match="at least two beats"):
        dance_beat_times(t[:1], 0, 2)


def test_inline_warnings():
    caus = pd.DataFrame(
        {
            "cau": ["W-1-1", "W-0-1", "C-1-1", "NIL", "W-9-1"],
            "dance_type": ["W", "W", "C", None, "W"],
            "kind": ["motion", "motion", "motion", "special", "motion"],
            "n_beats": [3, 6, 4, 1, 3],
        }
    )
    clips = pd.DataFrame(
        {
            "clip_id": ["a", "b", "c"],
            "cau": ["W-1-1", "W-0-1", "C-1-1"],
            "c3d_id": ["f", "f", "f"],
            "n_beats": [3, 12, 4],
        }
    )
    files = pd.DataFrame({"c3d_id": ["f"], "sha256": ["0" * 64]})
    lib = Library.from_tables(caus, clips, files)
    specs = (S("W-1-1", 3), S("C-1-1", 4), S("W-9-1", 3), S("W-0-1", 6), S("X-1-1", 2), S("NIL", 1))
    times = np.arange(20) * 1.0
    w = check_sequence(specs, "W", lib, beat_times_s=times, audio_duration_s=15.0)
    got = {(x.position, x.code) for x in w}
    assert got == {(1, "wrong_type"), (2, "no_mocap"), (3, "clip_beats"), (4, "unknown_cau"), (3, "beyond_audio")}
    assert "lasts 6 beats here but its clip lasts 12" in next(x.message for x in w if x.code == "clip_beats")
    assert check_sequence(specs[:1], "W", lib, beat_times_s=times, audio_duration_s=100.0) == []


@pytest.mark.parametrize(
    "op, after, beat",
    [
        (Place("W-1-1", 3, 4), False, 3),  # beat 4 is inside the 3-beat step that starts at beat 3: that step's start
        (Place("W-1-1", 3, 4), True, 6),  # just past the placed step
        (Place("W-1-1", 3, 20), False, 20),  # past the end: where it was asked for
        (Insert(2, "W-1-1", 3), False, 3),
        (Delete(1, 3), False, 1),
        (InsertNil(3), False, 6),  # at the end of the 6-beat dance
        (Move(2, 3, 0), False, 3),
    ],
)
def test_op_beat_is_where_the_edit_acts(op, after, beat):
    from choreo.dataset.editing import op_beat

    specs = (S("NIL", 1), S("W-0-1", 2), S("W-1-1", 3))  # steps start at beats 0, 1 and 3
    assert op_beat(specs, op, after=after) == beat
