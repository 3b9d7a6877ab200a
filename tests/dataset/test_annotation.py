"""Saving from the annotator: new dances, drafts, conflicts, submission and review rules."""

from __future__ import annotations

import re

import pytest

from choreo.dataset.annotation import annotator_slug, new_dance, review, save_draft, submit
from choreo.dataset.choreography import StepSpec, history, latest, steps_of
from choreo.dataset.demo import DEMO_TRACKS, beat_times_s
from choreo.dataset.editing import specs_from_steps
from choreo.dataset.music.placement import placement
from choreo.dataset.store import ConflictError, DatasetError
from choreo.dataset.validate import validate

W = DEMO_TRACKS[0]
SPECS = (StepSpec("NIL", 1), StepSpec("W-0-1", 6), StepSpec("W-1-1", 3))


def test_new_dance_is_a_draft_on_the_grid_and_validates(demo):
    grid = beat_times_s(W)
    row = new_dance(demo, W.track_id, "Ana Ruiz", grid, 3, SPECS)
    assert row.choreography_id == "DANCE_W_demo-waltz_Ana-Ruiz" and row.status == "draft" and row.grid_offset_beat == 3
    assert row.start_s == pytest.approx(grid[3]) and row.end_s == pytest.approx(grid[3 + 10])
    again = new_dance(demo, W.track_id, "Ana Ruiz", grid, 0)
    assert again.choreography_id.endswith("_2")
    errors = [f for f in validate(demo, decode_audio=False).findings if f.severity == "error"]
    assert errors == []


def test_second_of_two_saves_from_one_revision_is_refused_and_nothing_is_lost(demo):
    grid = beat_times_s(W)
    row = new_dance(demo, W.track_id, "Ana", grid, 0, SPECS)
    cid = row.choreography_id
    r2 = save_draft(demo, cid, 1, SPECS + (StepSpec("W-2-1", 3),), "Ana", "add W-2-1", grid, 0)
    with pytest.raises(ConflictError, match=r"revision 2 was saved by Ana .* while you edited revision 1"):
        save_draft(demo, cid, 1, SPECS[:1], "Bo", "mine", grid, 0)
    h = history(demo, cid)
    assert list(h["revision"]) == [1, 2] and r2 == 2
    assert specs_from_steps(steps_of(demo.read("steps"), cid, 2))[-1] == StepSpec("W-2-1", 3)


def test_review_workflow(demo):
    grid = beat_times_s(W)
    cid = new_dance(demo, W.track_id, "Ana", grid, 0, SPECS).choreography_id
    with pytest.raises(DatasetError, match="only submitted dances are reviewed"):
        review(demo, cid, 1, "Rita", True)
    r2 = submit(demo, cid, 1, SPECS, "Ana", grid_times_s=grid, offset_beat=0)
    with pytest.raises(DatasetError, match="another person reviews it"):
        review(demo, cid, r2, "Ana", True)
    with pytest.raises(DatasetError, match="say what to change"):
        review(demo, cid, r2, "Rita", False, "  ")
    r3 = review(demo, cid, r2, "Rita", False, "end on the downbeat")
    cur = latest(demo.read("choreographies")).set_index("choreography_id").loc[cid]
    assert (cur["status"], cur["annotator"], cur["comment"]) == ("draft", "Rita", "sent back: end on the downbeat")
    r4 = submit(demo, cid, r3, SPECS, "Ana")
    r5 = review(demo, cid, r4, "Rita", True)
    assert latest(demo.read("choreographies")).set_index("choreography_id").loc[cid, "status"] == "approved" and r5 == 5
    with pytest.raises(DatasetError, match="cannot be submitted"):
        submit(demo, cid, r5, (), "Ana")


def test_names_are_required_and_slugged(demo):
    with pytest.raises(DatasetError, match="enter your name"):
        new_dance(demo, W.track_id, "  ", beat_times_s(W), 0)
    assert annotator_slug("Ana María / crew #2") == "Ana-Mar-a-crew-2"
    with pytest.raises(DatasetError, match="no letters or digits"):
        annotator_slug("///")
    # names written in other scripts: a stable key of the person, one per person
    assert annotator_slug("李娜") == annotator_slug("李娜 ") != annotator_slug("王芳")
    assert annotator_slug("Ольга Иванова") == annotator_slug("ольга  иванова")
    assert re.fullmatch(r"p[0-9a-f]{8}", annotator_slug("李娜"))


def test_a_name_in_another_script_creates_dances_and_keeps_working_copies(demo):
    from choreo.dataset.annotation import WorkingCopy, read_working_copy, write_working_copy

    row = new_dance(demo, W.track_id, "李娜", beat_times_s(W), 0)
    assert row.annotator == "李娜" and row.choreography_id.startswith(f"DANCE_W_{W.track_id}_p")
    wc = WorkingCopy(row.choreography_id, "李娜", 1, tuple(SPECS), ("place W-1-1",), 1.0)
    write_working_copy(demo, wc)
    assert read_working_copy(demo, row.choreography_id, "李娜").specs == tuple(SPECS)
    assert read_working_copy(demo, row.choreography_id, "王芳") is None
    assert not [f for f in validate(demo, check_files=False).findings if f.severity == "error"]


def test_placement_snaps_without_a_valid_offset():
    import pandas as pd

    grid = beat_times_s(W)
    assert placement(pd.Series({"start_s": float(grid[4]), "grid_offset_beat": 4}), grid).how == "stored offset"
    p = placement(pd.Series({"start_s": float(grid[7]) + 0.05, "grid_offset_beat": None}), grid)
    assert (p.offset_beat, p.how) == (7, "snapped to the nearest beat")


@pytest.mark.parametrize(
    "a, b, same",
    [
        ("Ana Ruiz", "ana ruiz", True),
        ("Ana Ruiz", "  ANA   RUIZ ", True),
        ("Ana Ruiz", "Ana Ruíz", False),
        ("Ana", "Ana Ruiz", False),
    ],
)
def test_people_are_compared_ignoring_case_and_spacing(a, b, same):
    from choreo.dataset.annotation import same_person

    assert same_person(a, b) is same


def test_the_submitter_typed_differently_cannot_approve(demo):
    row = new_dance(demo, W.track_id, "Ana Ruiz", beat_times_s(W), 0, SPECS)
    rev = submit(demo, row.choreography_id, 1, SPECS, "Ana Ruiz")
    with pytest.raises(DatasetError, match="ana ruiz submitted this revision; another person reviews it"):
        review(demo, row.choreography_id, rev, "ana ruiz", True)


@pytest.mark.parametrize(
    "status, creator, editor, expected",
    [
        ("draft", "Ana", "ana", None),
        ("draft", "Ana", "Bo", "This is Ana's dance: your edits become revisions of it under your name."),
        ("approved", "Ana", "Bo", "This sends Ana's approved dance back to draft (its review starts again)."),
        ("submitted", "Ana", "ANA", "This sends your submitted dance back to draft."),
    ],
)
def test_what_an_edit_asks_first(status, creator, editor, expected):
    from choreo.dataset.annotation import edit_warning

    assert edit_warning(status, creator, editor) == expected


def test_a_burst_is_a_working_copy_then_one_revision(demo):
    from choreo.dataset.annotation import (
        WorkingCopy,
        commit_working_copy,
        discard_working_copy,
        read_working_copy,
        write_working_copy,
    )

    grid = beat_times_s(W)
    cid = new_dance(demo, W.track_id, "Ana Ruiz", grid, 0, SPECS).choreography_id
    steps = SPECS
    for i, cau in enumerate(("W-2-1", "W-1-1", "W-2-1", "W-4-1", "W-1-1")):  # five autosaved edits: no revision yet
        steps = steps + (StepSpec(cau, 3),)
        write_working_copy(
            demo,
            WorkingCopy(
                cid,
                "Ana Ruiz",
                1,
                steps,
                tuple(f"place {c}" for c in ("W-2-1", "W-1-1", "W-2-1", "W-4-1", "W-1-1")[: i + 1]),
                1.0 + i,
            ),
        )
    assert list(history(demo, cid)["revision"]) == [1]
    wc = read_working_copy(demo, cid, "ana  ruiz")  # the same person, however spelt
    assert wc is not None and wc.specs == steps and wc.base_revision == 1
    assert (
        read_working_copy(demo, cid, "Bo") is None and read_working_copy(demo, cid, "Ana.Ruiz") is None
    )  # nobody else sees it
    assert commit_working_copy(demo, wc, grid, 0) == 2
    h = history(demo, cid)
    assert (
        list(h["revision"]) == [1, 2]
        and h.iloc[-1]["comment"] == "autosave: 5 edits: place W-2-1; ... 2 more ...; place W-4-1; place W-1-1"
    )
    assert specs_from_steps(steps_of(demo.read("steps"), cid, 2)) == steps
    assert read_working_copy(demo, cid, "Ana Ruiz") is None
    # A copy made on revision 1 after Bo saved revision 3 is refused, and kept for the merge.
    save_draft(demo, cid, 2, SPECS, "Bo", "delete", grid, 0)
    late = WorkingCopy(cid, "Ana Ruiz", 2, steps + (StepSpec("NIL", 1),), ("insert NIL",), 9.0)
    write_working_copy(demo, late)
    with pytest.raises(ConflictError, match="revision 3 was saved by Bo"):
        commit_working_copy(demo, late, grid, 0)
    assert read_working_copy(demo, cid, "Ana Ruiz") == late
    assert discard_working_copy(demo, cid, "Ana Ruiz") and read_working_copy(demo, cid, "Ana Ruiz") is None
    assert list(history(demo, cid)["revision"]) == [1, 2, 3]  # nothing ever dropped
    assert [f for f in validate(demo, decode_audio=False).findings if f.severity == "error"] == []
