"""AppTest: every page renders on the demo and the real release; the Annotate page's editing, saving, conflicts and
review."""

from __future__ import annotations

import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest

from choreo.dataset.choreography import history, latest, steps_of
from choreo.dataset.editing import specs_from_steps

APP = str(Path(__file__).resolve().parents[2] / "annotator" / "app.py")
PAGES = [
    "screens/tracks.py",
    "screens/annotate.py",
    "screens/library.py",
    "screens/agreement.py",
    "screens/validate.py",
    "screens/export.py",
]


def open_app(ds_root: Path, monkeypatch, page: str | None = None, who: str | None = None) -> AppTest:
    monkeypatch.setattr(sys, "argv", ["app.py", str(ds_root)])
    at = AppTest.from_file(APP, default_timeout=60)
    at.run()
    if page:
        at.switch_page(page).run()
    if who:
        at.sidebar.text_input(key="annotator").input(who).run()
    return at


def new_waltz(demo, monkeypatch, who: str) -> AppTest:
    """The Annotate page, as ``who``, on a new dance of the demo Waltz."""
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who=who)
    at.selectbox(key="track").select("demo-waltz").run()
    at.selectbox(key="dance").select("+ new dance").run()
    ok(at.button(key="create_dance").click().run())
    return at


def ok(at: AppTest) -> AppTest:
    assert not at.exception, [e.message for e in at.exception]
    return at


class _Cells(HTMLParser):
    def __init__(self):
        super().__init__()
        self.rows: list[list[str]] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "tr":
            self.rows.append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.rows[-1].append("".join(self._cell))
            self._cell = None


def steps_table(at: AppTest) -> list[dict[str, str]]:
    """The Edit view's steps table as the person reads it: one dict per row, by column header."""
    (block,) = [h for h in at.get("html") if "choreo-steps-table" in h.proto.body]
    cells = _Cells()
    cells.feed(block.proto.body)
    head, *rows = cells.rows
    return [dict(zip(head, r)) for r in rows]


@pytest.mark.parametrize("page", PAGES)
def test_pages_render_on_demo(demo, monkeypatch, page):
    ok(open_app(demo.root, monkeypatch, page))


def test_tracks_page_lists_the_demo_tracks(demo, monkeypatch):
    at = ok(open_app(demo.root, monkeypatch))
    df = at.dataframe[0].value
    assert sorted(df["track"]) == ["demo-chacha", "demo-waltz"]
    assert set(df["status"]) == {"🟢 approved"} and set(df["grid"]) == {"corrected"}


@pytest.mark.parametrize("view", ["Edit", "Grid", "Preview", "Review & history", "Agreement"])
def test_annotate_views_render(demo, monkeypatch, view):
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Ana")
    ok(at.radio(key="view").set_value(view).run())


def cur(ds, cid):
    ch = latest(ds.read("choreographies")).set_index("choreography_id").loc[cid]
    return ch, specs_from_steps(steps_of(ds.read("steps"), cid, int(ch["revision"])))


def kept(ds, cid, who):
    """The person's working copy's steps (their autosaved edits not yet a revision), or None."""
    from choreo.dataset.annotation import read_working_copy

    wc = read_working_copy(ds, cid, who)
    return None if wc is None else [s.cau for s in wc.specs]


def seen(ds, cid, who):
    """The steps the person works on: their working copy, else the dance's newest revision."""
    k = kept(ds, cid, who)
    return k if k is not None else [s.cau for s in cur(ds, cid)[1]]


def seen_steps(ds, cid, who):
    """:func:`seen` as (CAU, beats) pairs."""
    from choreo.dataset.annotation import read_working_copy

    wc = read_working_copy(ds, cid, who)
    return [(s.cau, s.n_beats) for s in (wc.specs if wc is not None else cur(ds, cid)[1])]


def test_edit_autosaves_each_step_and_undo_redo(demo, monkeypatch):
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Ana")
    at.selectbox(key="track").select("demo-waltz").run()
    at.selectbox(key="palette_cau").select("W-4-1").run()
    at.number_input(key="at_beat").set_value(0).run()
    ok(at.button(key="btn_place").click().run())
    assert cur(demo, "DEMO_W_1")[0]["revision"] == 1  # demo's approved dance: asked first, nothing saved yet
    assert any("This sends demo's approved dance back to draft" in w.value for w in at.warning)
    ok(at.button(key="consent_yes").click().run())
    assert kept(demo, "DEMO_W_1", "Ana")[:2] == ["W-4-1", "W-0-1"]  # the three-beat CAU took over the three NIL waits
    table = steps_table(at)  # the table under the figure shows the edit, beats counted from the dance's start
    assert [r["cau"] for r in table] == kept(demo, "DEMO_W_1", "Ana")
    assert table[0]["start_beat"] == "0" and table[0]["n_beats"] == "3" and table[1]["start_beat"] == "3"
    assert cur(demo, "DEMO_W_1")[0]["revision"] == 1  # kept in Ana's working copy, not yet a revision
    ok(at.button(key="btn_undo").click().run())
    assert kept(demo, "DEMO_W_1", "Ana") is None  # undone back to the revision: nothing to keep
    assert [r["cau"] for r in steps_table(at)] == [s.cau for s in cur(demo, "DEMO_W_1")[1]]
    ok(at.button(key="btn_redo").click().run())
    at.number_input(key="run_from").set_value(0).run()
    at.number_input(key="at_beat").set_value(0).run()  # N waits at the beat cursor
    ok(at.button(key="btn_nil").click().run())
    assert kept(demo, "DEMO_W_1", "Ana")[:2] == ["NIL", "W-4-1"]
    assert at.number_input(key="at_beat").value == 1  # on the step the wait moved, after the wait
    ok(at.button(key="btn_delete").click().run())
    assert not any("beyond_audio" in w.value for w in at.warning)
    assert len(history(demo, "DEMO_W_1")) == 1
    ok(at.button(key="btn_save").click().run())  # Save now: the burst is one revision
    row, specs = cur(demo, "DEMO_W_1")
    assert row["revision"] == 2 and row["annotator"] == "Ana" and row["status"] == "draft"
    assert row["comment"].startswith("autosave: 3 edits: redo: place W-4-1 (3 beats) at beat 0;")
    assert [s.cau for s in specs[:2]] == ["W-4-1", "W-0-1"] and kept(demo, "DEMO_W_1", "Ana") is None


def test_conflicting_save_keeps_my_edit_and_merges(demo, monkeypatch):
    a = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Ana")
    b = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Bo")
    for at in (a, b):
        at.selectbox(key="track").select("demo-waltz").run()
    b.selectbox(key="palette_cau").select("W-4-1").run()
    b.number_input(key="run_from").set_value(0).run()
    ok(b.button(key="btn_insert").click().run())  # Bo's insert, kept unsaved on revision 1 ...
    ok(b.button(key="consent_yes").click().run())
    a.number_input(key="run_from").set_value(11).run()
    a.number_input(key="run_to").set_value(11).run()
    ok(a.button(key="btn_delete").click().run())  # ... when Ana deletes the last step and saves: revision 2
    ok(a.button(key="consent_yes").click().run())
    ok(a.button(key="btn_save").click().run())
    # Bo's insert was made on revision 1: refused when his burst ends (a tab with nothing unsaved would have taken
    # revision 2 before its edit instead)
    assert kept(demo, "DEMO_W_1", "Bo")[0] == "W-4-1" and kept(demo, "DEMO_W_1", "Ana") is None
    ok(b.button(key="btn_save").click().run())
    assert any("revision 2 was saved by Ana" in e.value for e in b.error)
    assert cur(demo, "DEMO_W_1")[0]["revision"] == 2
    ok(b.button(key="merge").click().run())
    row, specs = cur(demo, "DEMO_W_1")
    assert (
        row["revision"] == 3
        and row["annotator"] == "Bo"
        and "merged 1 of your edits into revision 2 by Ana" in row["comment"]
    )
    assert specs[0].cau == "W-4-1" and len(specs) == 12  # Bo's insert on top of Ana's delete
    assert list(history(demo, "DEMO_W_1")["annotator"]) == ["demo", "Ana", "Bo"]
    assert kept(demo, "DEMO_W_1", "Bo") is None  # merged and saved: the working copy is gone


def _approved(demo, who: str, reviewer: str) -> str:
    from choreo.dataset import annotation
    from choreo.dataset.choreography import StepSpec
    from choreo.dataset.music.pipeline import load_grid

    row = annotation.new_dance(
        demo, "demo-waltz", who, load_grid(demo, "demo-waltz")[1].times_s, 0, (StepSpec("W-1-1", 3),)
    )
    annotation.review(
        demo,
        row.choreography_id,
        annotation.submit(demo, row.choreography_id, 1, (StepSpec("W-1-1", 3),), who),
        reviewer,
        True,
    )
    return row.choreography_id


def test_dance_is_held_by_id_and_labels_do_not_change_with_saves(demo, monkeypatch):
    a_cid = _approved(demo, "Ari", "Rita")
    at = new_waltz(demo, monkeypatch, "Bea")
    b_cid = "DANCE_W_demo-waltz_Bea"
    box = at.selectbox(key="dance")
    assert box.value == b_cid and box.options == [
        f"{a_cid} - by Ari",
        f"{b_cid} - by Bea",
        "DEMO_W_1 - by demo",
        "+ new dance",
    ]
    for _ in range(3):
        ok(at.button(key="btn_place").click().run())
        ok(at.button(key="btn_save").click().run())
        assert at.selectbox(key="dance").options == box.options  # a save never changes what the selector shows
        assert at.selectbox(key="dance").value == b_cid
    assert len(history(demo, a_cid)) == 3 and not any("Go ahead" in w.value for w in at.warning)
    assert list(history(demo, a_cid)["status"])[-1] == "approved"


def test_editing_someone_elses_dance_asks_first(demo, monkeypatch):
    a_cid = _approved(demo, "Ari", "Rita")
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who="ari ")  # the same person, typed differently
    at.selectbox(key="track").select("demo-waltz").run()
    at.selectbox(key="dance").select(a_cid).run()
    ok(at.button(key="btn_nil").click().run())
    assert any("This sends your approved dance back to draft" in w.value for w in at.warning)
    ok(at.button(key="consent_no").click().run())
    assert len(history(demo, a_cid)) == 3
    ok(at.button(key="btn_nil").click().run())
    ok(at.button(key="consent_yes").click().run())
    ok(at.button(key="btn_nil").click().run())  # asked once per tab and dance
    ok(at.button(key="btn_save").click().run())
    h = history(demo, a_cid)
    assert list(h["status"])[-1] == "draft" and not any("Go ahead" in w.value for w in at.warning)
    other = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Bea")
    other.selectbox(key="track").select("demo-waltz").run()
    other.selectbox(key="dance").select(a_cid).run()
    ok(other.button(key="btn_nil").click().run())
    assert any("This is ari's dance" in w.value or "This is Ari's dance" in w.value for w in other.warning)


def test_new_dance_submit_review_restore(demo, monkeypatch):
    a = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Ana")
    a.selectbox(key="track").select("demo-waltz").run()
    a.selectbox(key="dance").select("+ new dance").run()
    a.number_input(key="new_start").set_value(3).run()
    ok(a.button(key="create_dance").click().run())
    cid = "DANCE_W_demo-waltz_Ana"
    assert a.selectbox(key="dance").value == cid
    a.selectbox(key="palette_cau").select("W-0-1").run()
    a.number_input(key="at_beat").set_value(0).run()
    ok(a.button(key="btn_place").click().run())
    ok(a.button(key="btn_submit").click().run())
    row, specs = cur(demo, cid)
    assert row["status"] == "submitted" and [s.cau for s in specs] == [
        "W-0-1",
        "NIL",
    ]  # the burst ends in the submission
    assert kept(demo, cid, "Ana") is None and len(history(demo, cid)) == 2
    r = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Rita")
    r.selectbox(key="track").select("demo-waltz").run()
    r.selectbox(key="dance").select(cid).run()
    r.radio(key="view").set_value("Review & history").run()
    r.text_input(key="review_comment").input("start on the downbeat").run()
    ok(r.button(key="review_False").click().run())
    row, _ = cur(demo, cid)
    assert (row["status"], row["annotator"], row["comment"]) == ("draft", "Rita", "sent back: start on the downbeat")
    r.selectbox(key="history_pick").select(1).run()
    ok(r.button(key="restore").click().run())
    row, specs = cur(demo, cid)
    assert row["comment"] == "restored revision 1" and [s.cau for s in specs] == ["NIL"]
    assert row["end_s"] == grid_end_s(demo, row, specs)  # where the restored steps end, not where W-0-1 ended


def grid_end_s(ds, row, specs) -> float:
    """Where the steps of a dance end on its track's beat grid."""
    from choreo.dataset.music.pipeline import load_grid

    g = load_grid(ds, str(row["track_id"]))[1].times_s
    return float(g[int(row["grid_offset_beat"]) + sum(s.n_beats for s in specs)])


def _placed_then_closed(demo, monkeypatch, cau: str) -> str:
    """Bea places ``cau`` three times on a new Waltz dance (a burst of autosaved edits), then her tab closes."""
    monkeypatch.setenv("CHOREO_BURST_IDLE_S", "3600")
    at = new_waltz(demo, monkeypatch, "Bea")
    at.selectbox(key="palette_cau").select(cau).run()
    for _ in range(3):
        ok(at.button(key="btn_place").click().run())
    return "DANCE_W_demo-waltz_Bea"


def _opened(demo, monkeypatch, who: str, cid: str) -> AppTest:
    """A new tab of ``who`` on the dance ``cid`` of the demo Waltz."""
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who=who)
    at.selectbox(key="track").select("demo-waltz").run()
    at.selectbox(key="dance").select(cid).run()
    return at


def test_a_restored_burst_saved_at_once_ends_on_the_grid(demo, monkeypatch):
    cid = _placed_then_closed(demo, monkeypatch, "W-3-1")
    again = _opened(demo, monkeypatch, "Bea", cid)
    ok(again.button(key="btn_save").click().run())  # Save now, with no edit since the restore
    row, specs = cur(demo, cid)
    assert [s.cau for s in specs] == ["NIL", "W-3-1", "W-3-1", "W-3-1"] and row["end_s"] == grid_end_s(demo, row, specs)


def test_without_a_beat_grid_saves_keep_the_implied_tempo(demo, monkeypatch):
    """A track with no grid shows one at the tempo its dance implies; adding beats moves the dance's end along it,
    so the tempo, and every beat mark, stays where it was."""
    with demo.transaction("the waltz's grid is gone") as txn:
        beats = txn.read("beats")
        txn.write("beats", beats[beats["track_id"] != "demo-waltz"])
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Ana")
    at.selectbox(key="track").select("demo-waltz").run()
    cid = at.session_state["_editing"]
    (warning,) = [w.value for w in at.warning if "has no beat grid yet" in w.value]
    at.sidebar.toggle(key="autosave").set_value(False).run()
    for _ in range(4):
        at.number_input(key="at_beat").set_value(0).run()
        ok(at.button(key="btn_nil").click().run())
        if "consent_yes" in [b.key for b in at.button]:
            ok(at.button(key="consent_yes").click().run())
    ok(at.button(key="btn_save").click().run())
    h = history(demo, cid)
    assert len(h) == 2
    row, specs = cur(demo, cid)
    assert [w.value for w in at.warning if "has no beat grid yet" in w.value] == [warning]  # the same bpm
    first = h.iloc[0]
    n0 = sum(s.n_beats for s in specs_from_steps(steps_of(demo.read("steps"), cid, 1)))
    period0 = (first["end_s"] - first["start_s"]) / n0
    assert (row["end_s"] - row["start_s"]) / sum(s.n_beats for s in specs) == pytest.approx(period0)


def test_grid_correction_is_previewed_then_saved(demo, monkeypatch):
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Ana")
    at.radio(key="view").set_value("Grid").run()
    at.selectbox(key="grid_op").select("double").run()
    ok(at.button(key="grid_apply").click().run())
    assert any("Candidate: 119 beats" in c.value and "not saved" in c.value for c in at.caption)
    ok(at.button(key="grid_save").click().run())
    from choreo.dataset.music.pipeline import load_grid

    assert len(load_grid(demo, "demo-chacha")[1]) == 119


@pytest.mark.slow
def test_library_defines_a_clip(demo, monkeypatch):
    at = open_app(demo.root, monkeypatch, "screens/library.py", who="Ana")
    at.selectbox(key="lib_c3d").select("demo-W").run()
    at.selectbox(key="lib_clip").select("+ new clip").run()
    at.slider(key="clip_range:demo-W:+ new clip").set_value((10, 130)).run()
    at.selectbox(key="clip_cau:demo-W:+ new clip").select("W-2-1").run()
    at.text_input(key="clip_id:demo-W:+ new clip:W-2-1").input("W-2-1@take2").run()
    ok(at.button(key="clip_save").click().run())
    clip = demo.read("clips").set_index("clip_id").loc["W-2-1@take2"]
    assert (clip["cau"], clip["start_frame"], clip["end_frame"], clip["n_beats"]) == ("W-2-1", 10.0, 130.0, 3)
    for view in ["3D view", "Gap report", "Kinematic beats"]:
        ok(at.radio(key="lib_view").set_value(view).run())
    ok(at.button(key="kin_detect").click().run())
    assert set(demo.read("clip_kinematics")["clip_id"]) == set(
        demo.read("clips").query("c3d_id == 'demo-W'")["clip_id"]
    )


@pytest.mark.slow
def test_two_editors_of_one_clip_neither_undoes_the_other(demo, monkeypatch):
    """Ana and Bo have the same clip open. A form nobody touched follows the other's save; one with changes in it
    keeps them, says what the clip is now, and refuses to save over the other's edit until its values are loaded."""
    clip, sk = "W-0-1@demo-W", "clip_range:demo-W:W-0-1@demo-W"
    bk = "clip_beats:demo-W:W-0-1@demo-W:W-0-1"

    def opened(who: str) -> AppTest:
        at = open_app(demo.root, monkeypatch, "screens/library.py", who=who)
        at.selectbox(key="lib_c3d").select("demo-W").run()
        return ok(at.selectbox(key="lib_clip").select(clip).run())

    def now() -> tuple:
        c = demo.read("clips").set_index("clip_id").loc[clip]
        return float(c["start_frame"]), float(c["end_frame"]), int(c["n_beats"])

    ana, bo = opened("Ana"), opened("Bo")
    bo.slider(key=sk).set_value((20, 150)).run()
    bo.number_input(key=bk).set_value(4).run()
    ok(bo.button(key="clip_save").click().run())
    assert now() == (20.0, 150.0, 4)
    ok(ana.run())  # Ana's untouched form follows
    assert any("was changed by someone else: the fields show it as it is now" in i.value for i in ana.info)
    assert (ana.slider(key=sk).value, ana.number_input(key=bk).value) == ((20, 150), 4)
    ana.number_input(key=bk).set_value(5).run()
    ok(ana.button(key="clip_save").click().run())
    assert now() == (20.0, 150.0, 5)  # her save kept Bo's range
    ok(bo.run())
    assert bo.number_input(key=bk).value == 5  # and Bo's form follows hers
    bo.slider(key=sk).set_value((30, 150)).run()  # Bo starts a change ...
    ana.number_input(key=bk).set_value(6).run()
    ok(ana.button(key="clip_save").click().run())  # ... while Ana saves another
    ok(bo.run())
    assert bo.slider(key=sk).value == (30, 150) and any("Save is refused" in w.value for w in bo.warning)
    ok(bo.button(key="clip_save").click().run())
    assert any("was changed by someone else since you opened it" in e.value for e in bo.error)
    assert now() == (20.0, 150.0, 6)
    ok(bo.button(key="clip_reload").click().run())
    assert (bo.slider(key=sk).value, bo.number_input(key=bk).value) == ((20, 150), 6) and not bo.warning
    bo.slider(key=sk).set_value((30, 150)).run()
    ok(bo.button(key="clip_save").click().run())
    assert now() == (30.0, 150.0, 6)


@pytest.mark.slow
def test_an_untouched_form_of_a_clip_without_beats_follows_another_save(demo, monkeypatch):
    """A clip with no beats fills Beats with its CAU's nominal count: that is not a change of the person's."""
    with demo.transaction("a clip without beats") as txn:
        clips = txn.read("clips")
        clips["n_beats"] = clips["n_beats"].astype(object)
        clips.loc[clips["clip_id"] == "W-0-1@demo-W", "n_beats"] = None
        txn.write("clips", clips)
    sk = "clip_range:demo-W:W-0-1@demo-W"
    ana, bo = (open_app(demo.root, monkeypatch, "screens/library.py", who=w) for w in ("Ana", "Bo"))
    for at in (ana, bo):
        at.selectbox(key="lib_c3d").select("demo-W").run()
        ok(at.selectbox(key="lib_clip").select("W-0-1@demo-W").run())
    bo.slider(key=sk).set_value((20, 150)).run()
    ok(bo.button(key="clip_save").click().run())
    ok(ana.run())
    assert not ana.warning and any("the fields show it as it is now" in i.value for i in ana.info)
    assert ana.slider(key=sk).value == (20, 150)


@pytest.mark.realdata
def test_real_release_tracks_and_annotate(release_ds, monkeypatch):
    at = ok(open_app(release_ds.root, monkeypatch))
    df = at.dataframe[0].value
    assert len(df) == 57 and (df["status"] == "🟢 approved").sum() > 0
    at.switch_page("screens/annotate.py").run()
    at.selectbox(key="track").select("T-7").run()
    ok(at)
    assert at.selectbox(key="dance").value == "DANCE_T_7"
    assert any("beyond the audio" in x.label for x in at.expander)  # the warnings, summed up in one line
    assert any("no beat grid yet" in w.value for w in at.warning)
    steps = steps_table(at)
    assert len(steps) > 10 and any(r["cau"].startswith("T-") for r in steps)
    at.switch_page("screens/validate.py").run()
    ok(at)
    assert "annotate?track=T-7&dance=DANCE_T_7" in set(at.dataframe[0].value["open"])


def test_name_and_autosave_survive_page_changes(demo, monkeypatch):
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Ana Ruiz")
    at.sidebar.toggle(key="autosave").set_value(False).run()
    for page in ("screens/library.py", "screens/tracks.py", "screens/annotate.py"):
        ok(at.switch_page(page).run())
        assert (
            at.sidebar.text_input(key="annotator").value == "Ana Ruiz"
            and at.sidebar.toggle(key="autosave").value is False
        )
    assert at.query_params["annotator"] in ("Ana Ruiz", ["Ana Ruiz"]) and at.query_params["autosave"] in (
        "off",
        ["off"],
    )
    assert at.button(key="btn_save")  # autosave off: the Save draft button is there


def test_the_track_and_dance_survive_page_changes(demo, monkeypatch):
    """Annotate -> Library -> Tracks -> Annotate comes back to the dance being edited, not to the first track's
    first dance (Streamlit forgets a page's widgets once another page has run)."""
    at = new_waltz(demo, monkeypatch, "Ana Ruiz")
    cid = at.selectbox(key="dance").value
    assert cid != "+ new dance" and at.selectbox(key="track").value == "demo-waltz"
    at.button(key="btn_nil").click().run()
    for page in ("screens/library.py", "screens/tracks.py", "screens/annotate.py"):
        ok(at.switch_page(page).run())
    assert (at.selectbox(key="track").value, at.selectbox(key="dance").value) == ("demo-waltz", cid)
    # a choice made after coming back is the one remembered next
    at.selectbox(key="track").select("demo-chacha").run()
    chacha = at.selectbox(key="dance").value
    ok(at.switch_page("screens/library.py").run())
    ok(at.switch_page("screens/annotate.py").run())
    assert (at.selectbox(key="track").value, at.selectbox(key="dance").value) == ("demo-chacha", chacha)
    at.selectbox(key="dance").select("+ new dance").run()  # a dance being started, too
    ok(at.switch_page("screens/tracks.py").run())
    ok(at.switch_page("screens/annotate.py").run())
    assert (at.selectbox(key="track").value, at.selectbox(key="dance").value) == ("demo-chacha", "+ new dance")


def test_the_beat_cursor_stays_where_it_was_across_pages_and_views(demo, monkeypatch):
    """Streamlit forgets the cursor's widget while another page (or the Grid view) runs; coming back, the next
    placement goes where the person left the cursor, not to the dance's beat 0."""
    at = new_waltz(demo, monkeypatch, "Ana Ruiz")
    cid = at.selectbox(key="dance").value
    at.selectbox(key="palette_cau").select("W-1-1").run()
    ok(at.button(key="btn_place").click().run())
    ok(at.button(key="btn_place").click().run())
    assert at.number_input(key="at_beat").value == 7  # after NIL and two 3-beat steps
    for page in ("screens/library.py", "screens/tracks.py", "screens/annotate.py"):
        ok(at.switch_page(page).run())
    assert at.selectbox(key="dance").value == cid and at.number_input(key="at_beat").value == 7
    at.number_input(key="at_beat").set_value(4).run()  # a cursor the person moved is kept too
    ok(at.radio(key="view").set_value("Grid").run())
    ok(at.radio(key="view").set_value("Edit").run())
    assert at.number_input(key="at_beat").value == 4
    at.selectbox(key="palette_cau").select("W-2-1").run()
    ok(at.button(key="btn_place").click().run())
    assert seen(demo, cid, "Ana Ruiz") == ["NIL", "W-1-1", "W-2-1", "W-1-1"]


@pytest.mark.slow
def test_the_edit_fields_stay_as_the_person_left_them_across_pages_and_views(demo, monkeypatch):
    """The palette's CAU and its beats, *click places*, the run of steps and the x axis come back as they were after
    another page or the Grid view; the CAU's beats were 1 (the field's least), so the next placement of the first
    CAU, 6 beats, would have been a 1-beat step."""
    at = new_waltz(demo, monkeypatch, "Ana Ruiz")
    cid = at.selectbox(key="dance").value
    assert at.selectbox(key="palette_cau").value == "W-0-1" and at.number_input(key="step_beats").value == 6
    for page in ("screens/library.py", "screens/annotate.py"):
        ok(at.switch_page(page).run())
    assert at.number_input(key="step_beats").value == 6  # the first CAU's own beats, not 1
    ok(at.button(key="btn_place").click().run())
    assert seen_steps(demo, cid, "Ana Ruiz")[-1] == ("W-0-1", 6)

    at.radio(key="x_axis").set_value("bars").run()
    at.selectbox(key="palette_cau").select("W-3-1").run()
    at.number_input(key="step_beats").set_value(4).run()
    at.toggle(key="click_places").set_value(True).run()
    ok(at.button(key="btn_place").click().run())
    ok(at.button(key="btn_place").click().run())
    at.number_input(key="run_from").set_value(1).run()
    at.number_input(key="run_to").set_value(2).run()
    at.number_input(key="move_to").set_value(1).run()
    fields = lambda: (  # noqa: E731
        at.radio(key="x_axis").value,
        at.selectbox(key="palette_cau").value,
        at.number_input(key="step_beats").value,
        at.toggle(key="click_places").value,
        at.number_input(key="run_from").value,
        at.number_input(key="run_to").value,
        at.number_input(key="move_to").value,
    )
    at.selectbox(key="play_from").select("a beat").run()
    at.number_input(key="play_beat").set_value(3).run()
    left = fields()
    assert left == ("bars", "W-3-1", 4, True, 1, 2, 1)
    for page in ("screens/library.py", "screens/tracks.py", "screens/annotate.py"):
        ok(at.switch_page(page).run())
    assert at.selectbox(key="dance").value == cid and fields() == left
    assert at.selectbox(key="play_from").value == "a beat" and at.number_input(key="play_beat").value == 3
    ok(at.radio(key="view").set_value("Grid").run())
    for page in ("screens/library.py", "screens/annotate.py"):
        ok(at.switch_page(page).run())
    assert at.radio(key="view").value == "Grid"  # the view the dance was left on
    ok(at.radio(key="view").set_value("Edit").run())
    assert fields() == left
    ok(at.button(key="btn_duplicate").click().run())  # the run the person chose, steps 1-2
    assert seen_steps(demo, cid, "Ana Ruiz") == [
        ("NIL", 1),
        ("W-0-1", 6),
        ("W-3-1", 4),
        ("W-0-1", 6),
        ("W-3-1", 4),
        ("W-3-1", 4),
    ]
    ok(at.button(key="btn_place").click().run())  # the chosen CAU with the chosen beats
    assert seen_steps(demo, cid, "Ana Ruiz")[-1] == ("W-3-1", 4)
    assert not at.warning or not any("default value" in w.value for w in at.warning)


def test_a_reload_keeps_name_and_autosave_from_the_url(demo, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["app.py", str(demo.root)])
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params.update({"annotator": "Bo", "autosave": "off"})
    ok(at.run())
    assert at.sidebar.text_input(key="annotator").value == "Bo" and at.sidebar.toggle(key="autosave").value is False


def test_a_burst_of_edits_is_one_revision(demo, monkeypatch):
    from dataclasses import replace

    at = new_waltz(demo, monkeypatch, "Bea")
    cid = "DANCE_W_demo-waltz_Bea"
    for cau in ("W-1-1", "W-2-1", "W-1-1", "W-4-1"):
        at.selectbox(key="palette_cau").select(cau).run()
        ok(at.button(key="btn_place").click().run())
    ok(at.button(key="btn_undo").click().run())
    assert len(history(demo, cid)) == 1 and kept(demo, cid, "Bea") == ["NIL", "W-1-1", "W-2-1", "W-1-1"]
    e = at.session_state[session_key(cid)]
    e.working = replace(e.working, updated_at_s=e.working.updated_at_s - 3600)  # an hour without an edit ...
    ok(at.run())  # ... ends the burst at the next rerun: one revision for five edits
    h = history(demo, cid)
    assert len(h) == 2 and h.iloc[-1]["comment"].startswith("autosave: 5 edits: place W-1-1 (3 beats) at beat 1;")
    assert [s.cau for s in cur(demo, cid)[1]] == ["NIL", "W-1-1", "W-2-1", "W-1-1"] and kept(demo, cid, "Bea") is None
    ok(at.button(key="btn_nil").click().run())
    assert len(history(demo, cid)) == 2
    at.selectbox(key="dance").select("DEMO_W_1").run()  # switching dance ends the burst too
    assert len(history(demo, cid)) == 3
    at.selectbox(key="dance").select(cid).run()
    ok(at.button(key="btn_nil").click().run())
    ok(at.switch_page("screens/library.py").run())  # and so does leaving the page
    assert len(history(demo, cid)) == 4 and kept(demo, cid, "Bea") is None


def _rest(at: AppTest, cid: str) -> None:
    """An hour passes without an edit: the next rerun ends the burst."""
    from dataclasses import replace

    e = at.session_state[session_key(cid)]
    e.working = replace(e.working, updated_at_s=e.working.updated_at_s - 3600)


def test_a_burst_ends_with_the_edits_it_kept_not_those_made_after(demo, monkeypatch):
    """Edits made with autosave turned off mid-burst, or under another name typed into the same tab, are not the
    burst's: its revision holds what it kept, in its author's name, and the rest stays for its own save."""
    at = new_waltz(demo, monkeypatch, "Bea")
    cid = "DANCE_W_demo-waltz_Bea"
    at.selectbox(key="palette_cau").select("W-1-1").run()
    ok(at.button(key="btn_place").click().run())  # kept
    at.sidebar.toggle(key="autosave").set_value(False).run()
    at.selectbox(key="palette_cau").select("W-2-1").run()
    ok(at.button(key="btn_place").click().run())  # tried with autosave off: not kept
    assert kept(demo, cid, "Bea") == ["NIL", "W-1-1"]
    _rest(at, cid)
    ok(at.number_input(key="at_beat").set_value(1).run())  # any rerun after the rest
    row, specs = cur(demo, cid)
    assert (int(row["revision"]), row["comment"]) == (2, "autosave: place W-1-1 (3 beats) at beat 1")
    assert [x.cau for x in specs] == ["NIL", "W-1-1"] and kept(demo, cid, "Bea") is None
    e = at.session_state[session_key(cid)]
    assert [x.cau for x in e.history.present] == ["NIL", "W-1-1", "W-2-1"] and e.history.dirty
    assert at.button(key="btn_save").label == "Save draft (unsaved changes)"
    ok(at.button(key="btn_undo").click().run())  # undo goes back to the revision just saved: nothing unsaved
    assert not at.session_state[session_key(cid)].history.dirty
    ok(at.button(key="btn_redo").click().run())
    ok(at.button(key="btn_save").click().run())
    assert [x.cau for x in cur(demo, cid)[1]] == ["NIL", "W-1-1", "W-2-1"] and len(history(demo, cid)) == 3
    # autosave on again: Bea keeps one more edit, then Bo types his name into her tab and edits
    at.sidebar.toggle(key="autosave").set_value(True).run()
    at.selectbox(key="palette_cau").select("W-4-1").run()
    ok(at.button(key="btn_place").click().run())
    at.sidebar.text_input(key="annotator").input("Bo").run()
    ok(at.button(key="btn_nil").click().run())
    assert any("Go ahead" in w.value for w in at.warning)  # Bo is asked before he edits Bea's draft
    ok(at.button(key="consent_yes").click().run())
    h = history(demo, cid)
    assert (int(h.iloc[-1]["revision"]), h.iloc[-1]["annotator"]) == (4, "Bea")
    assert h.iloc[-1]["comment"] == "autosave: place W-4-1 (3 beats) at beat 7"
    assert [x.cau for x in cur(demo, cid)[1]] == ["NIL", "W-1-1", "W-2-1", "W-4-1"]
    assert kept(demo, cid, "Bo") is not None and kept(demo, cid, "Bo").count("NIL") == 2


def test_a_name_in_another_script_annotates_like_any_other(demo, monkeypatch):
    from choreo.dataset.annotation import annotator_slug

    at = new_waltz(demo, monkeypatch, "李娜")
    cid = f"DANCE_W_demo-waltz_{annotator_slug('李娜')}"
    assert at.selectbox(key="dance").value == cid
    at.selectbox(key="palette_cau").select("W-1-1").run()
    ok(at.button(key="btn_place").click().run())
    assert kept(demo, cid, "李娜") == ["NIL", "W-1-1"] and not at.error
    ok(at.button(key="btn_save").click().run())  # Save now: the burst is one revision in her name
    row, specs = cur(demo, cid)
    assert (row["annotator"], [s.cau for s in specs]) == ("李娜", ["NIL", "W-1-1"])


def test_a_closed_tab_loses_nothing_and_only_its_author_sees_the_copy(demo, monkeypatch):
    cid = _placed_then_closed(demo, monkeypatch, "W-1-1")
    other = _opened(demo, monkeypatch, "Bo", cid)
    assert [x.cau for x in other.session_state[session_key(cid)].history.present] == [
        "NIL"
    ]  # Bo sees the dance, not Bea's copy
    again = _opened(demo, monkeypatch, "bea", cid)  # Bea reopens it, in another tab
    assert [x.cau for x in again.session_state[session_key(cid)].history.present] == ["NIL", "W-1-1", "W-1-1", "W-1-1"]
    assert any("restored your 3 unsaved edits" in c.value for c in again.caption)
    assert len(history(demo, cid)) == 1
    again.selectbox(key="palette_cau").select("W-2-1").run()
    ok(again.button(key="btn_place").click().run())  # the burst goes on ...
    ok(again.button(key="btn_save").click().run())  # ... and is one revision
    h = history(demo, cid)
    assert list(h["revision"]) == [1, 2] and h.iloc[-1]["annotator"] == "bea"
    assert [s.cau for s in cur(demo, cid)[1]] == ["NIL", "W-1-1", "W-1-1", "W-1-1", "W-2-1"] and kept(
        demo, cid, "Bea"
    ) is None


def session_key(cid: str) -> str:
    from choreo.annotator.widgets import EDIT

    return EDIT.of(cid).name


def test_undo_puts_the_beat_cursor_back_and_placing_past_the_end_asks(demo, monkeypatch):
    at = new_waltz(demo, monkeypatch, "Bea")
    cid = "DANCE_W_demo-waltz_Bea"
    at.selectbox(key="palette_cau").select("W-1-1").run()
    ok(at.button(key="btn_place").click().run())  # at beat 1, the end of the new dance's one NIL
    assert at.number_input(key="at_beat").value == 4
    ok(at.button(key="btn_undo").click().run())
    assert at.number_input(key="at_beat").value == 1
    ok(at.button(key="btn_redo").click().run())
    assert at.number_input(key="at_beat").value == 4
    at.number_input(key="at_beat").set_value(9).run()
    ok(at.button(key="btn_place").click().run())
    assert any(
        "Beat 9 is past the end of the dance (beat 4): placing W-1-1 there adds 5 NIL waits" in w.value
        for w in at.warning
    )
    assert seen(demo, cid, "Bea") == ["NIL", "W-1-1"]
    ok(at.button(key="consent_yes").click().run())
    assert seen(demo, cid, "Bea") == ["NIL", "W-1-1"] + ["NIL"] * 5 + ["W-1-1"]


@pytest.mark.slow
def test_clip_frame_range_takes_typed_frames_one_at_a_time(demo, monkeypatch):
    at = open_app(demo.root, monkeypatch, "screens/library.py", who="Ana")
    at.selectbox(key="lib_c3d").select("demo-W").run()
    at.selectbox(key="lib_clip").select("+ new clip").run()
    k = "clip_range:demo-W:+ new clip"
    at.number_input(key=k + ":a").set_value(17).run()
    at.number_input(key=k + ":b").increment().run()  # one frame further
    lo, hi = at.slider(key=k).value
    assert lo == 17 and hi == at.number_input(key=k + ":b").value
    at.slider(key=k).set_value((30, 95)).run()
    assert (at.number_input(key=k + ":a").value, at.number_input(key=k + ":b").value) == (30, 95)
    at.selectbox(key="clip_cau:demo-W:+ new clip").select("W-2-1").run()
    at.text_input(key="clip_id:demo-W:+ new clip:W-2-1").input("W-2-1@typed").run()
    ok(at.button(key="clip_save").click().run())
    clip = demo.read("clips").set_index("clip_id").loc["W-2-1@typed"]
    assert (clip["start_frame"], clip["end_frame"]) == (30.0, 95.0)


def test_duplicate_audio_upload_names_the_existing_track(demo, monkeypatch):
    from choreo.annotator.uploads import DuplicateUpload, add_track_upload

    data = demo.resolve(str(demo.read("tracks").set_index("track_id").loc["demo-waltz", "path"])).read_bytes()
    with pytest.raises(DuplicateUpload, match="is already track demo-waltz"):
        add_track_upload(demo, "waltz again.wav", data, "W")


@pytest.mark.slow
def test_model_draft_is_shown_then_accepted_with_the_run_in_the_comment(demo, monkeypatch, tmp_path):
    import subprocess

    from choreo.dataset.music.pipeline import run_features

    run_features(demo, ["demo-waltz"], workers=1)
    run_dir = tmp_path / "runs" / "ngram"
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
            str(run_dir),
            "--heldout",
            "0",
        ],
        check=True,
        capture_output=True,
    )
    monkeypatch.setenv("CHOREO_RUNS", str(tmp_path / "runs"))
    at = new_waltz(demo, monkeypatch, "Bea")
    cid = "DANCE_W_demo-waltz_Bea"
    at.number_input(key="model_from").set_value(1).run()
    at.number_input(key="model_to").set_value(25).run()
    for page in ("screens/library.py", "screens/annotate.py"):  # a look at the library between span and request
        ok(at.switch_page(page).run())
    assert (at.number_input(key="model_from").value, at.number_input(key="model_to").value) == (1, 25)
    assert at.selectbox(key="model_run").value == str(run_dir)
    ok(at.button(key="model_ask").click().run())
    draft = at.session_state[f"model_draft:{cid}"]
    assert draft["steps"] and all(c.startswith("W-") and b >= 1 for c, b, _ in draft["steps"])
    assert "run " in draft["settings"] and "ngram" in draft["settings"]
    first = draft["steps"][0]
    ok(at.button(key="model_next").click().run())
    row, specs = cur(demo, cid)
    assert row["comment"].startswith(f"accepted model draft step {first[0]} at beat {first[1]} (run ")
    ok(at.button(key="model_all").click().run())
    row, specs = cur(demo, cid)
    assert "accepted" in row["comment"] and "ngram" in row["comment"]
    assert [s.cau for s in specs if s.cau != "NIL"] == [c for c, _, _ in draft["steps"]]
    assert f"model_draft:{cid}" not in at.session_state


def test_a_model_draft_accepted_after_agreeing_is_taken_once(demo, monkeypatch, tmp_path):
    """Accepting a draft on a dance that is not one's own asks first; after Yes, the steps are in the dance and no
    longer offered, so a second Accept all cannot place them twice."""
    (tmp_path / "runs" / "r").mkdir(parents=True)
    (tmp_path / "runs" / "r" / "run.json").write_text("{}")  # the panel lists it; the draft below is not asked of it
    monkeypatch.setenv("CHOREO_RUNS", str(tmp_path / "runs"))
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Bea")
    at.selectbox(key="track").select("demo-waltz").run()
    cid = at.session_state["_editing"]
    before = [x.cau for x in cur(demo, cid)[1]]
    # what a run's answer leaves in the tab (see test_model_draft_is_shown_then_accepted_with_the_run_in_the_comment)
    at.session_state[f"model_draft:{cid}"] = {"settings": "run R", "steps": [("W-1-1", 0, 3), ("W-2-1", 3, 3)]}
    ok(at.run())
    ok(at.button(key="model_next").click().run())
    assert any("Go ahead" in w.value for w in at.warning) and len(history(demo, cid)) == 1  # asked, nothing taken
    ok(at.button(key="consent_yes").click().run())
    assert at.session_state[f"model_draft:{cid}"]["steps"] == [("W-2-1", 3, 3)]
    ok(at.button(key="model_all").click().run())
    assert f"model_draft:{cid}" not in at.session_state and "model_all" not in [b.key for b in at.button]
    after = [x.cau for x in cur(demo, cid)[1]]
    assert after.count("W-1-1") == before.count("W-1-1") + 1 and after.count("W-2-1") == before.count("W-2-1") + 1


def test_model_draft_without_a_run_says_how_to_train_one(demo, monkeypatch, tmp_path):
    monkeypatch.setenv("CHOREO_RUNS", str(tmp_path / "no-runs"))
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Bea")
    assert any("No trained run found" in i.value and "choreo train cau" in i.value for i in at.info)


def test_the_steps_table_escapes_names_and_leaves_missing_times_empty():
    import pandas as pd

    from choreo.annotator.views.steps import steps_table_html

    df = pd.DataFrame({"step": [0, 1], "cau": ["<b>W-1</b>", "NIL"], "start_s": [None, None]})
    body = steps_table_html(df)
    assert "<b>W-1</b>" not in body and "&lt;b&gt;W-1&lt;/b&gt;" in body
    assert "<td></td>" in body and "None" not in body  # no beat grid: no times, and no word "None"
    assert body.count("<td class='num'>") == 2 and "<th class='num'>step</th>" in body  # numbers: right-aligned
    times = steps_table_html(pd.DataFrame({"start_s": [0.5, 1.1666]}))
    assert ">0.50<" in times and ">1.17<" in times  # seconds to the hundredth, as the caption gives them


def test_a_change_sent_with_the_page_change_is_kept(demo, monkeypatch):
    """The person changes the CAU's beats and the x axis and goes to Library before the app has run with them (a
    quick click, a busy server): the page change carries them, and Annotate shows them on return."""
    at = new_waltz(demo, monkeypatch, "Ana Ruiz")
    at.radio(key="x_axis").set_value("bars")
    at.number_input(key="step_beats").set_value(5)
    ok(at.switch_page("screens/library.py").run())  # the only run with the new values is Library's
    ok(at.switch_page("screens/annotate.py").run())
    assert at.radio(key="x_axis").value == "bars" and at.number_input(key="step_beats").value == 5


def test_names_and_comments_show_as_written(demo, monkeypatch):
    """A name in the address with Markdown in it, another person's name with HTML and a reviewer's comment are shown as
    typed: the page sends them escaped (never bold, a link, a tag or a colour), and the history table as they are."""
    from choreo.dataset import annotation
    from choreo.dataset.choreography import StepSpec
    from choreo.dataset.music.pipeline import load_grid

    eve, ari, comment = "**Eve** [link](http://evil)", "<b>Ari</b> :red[x]", "**fix** <i>the end</i>"
    row = annotation.new_dance(
        demo, "demo-waltz", ari, load_grid(demo, "demo-waltz")[1].times_s, 0, (StepSpec("W-1-1", 3),)
    )
    cid = row.choreography_id
    submitted = annotation.submit(demo, cid, 1, (StepSpec("W-1-1", 3),), ari)
    annotation.review(demo, cid, submitted, "Rita", False, comment)  # sent back to draft, with what to change
    monkeypatch.setattr(sys, "argv", ["app.py", str(demo.root)])
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params.update({"annotator": eve, "autosave": "off"})
    ok(at.run())
    ok(at.switch_page("screens/annotate.py").run())
    at.selectbox(key="track").select("demo-waltz").run()
    ok(at.selectbox(key="dance").select(cid).run())
    assert r"Saving as **\*\*Eve\*\* \[link\](http\://evil)**" in [c.value for c in at.sidebar.caption]
    asked = r"This is \<b\>Ari\</b\> \:red\[x\]'s dance: your edits become revisions of it under your name."
    assert any(c.value.startswith(":material/front_hand: " + asked) for c in at.caption)
    ok(at.button(key="btn_nil").click().run())
    assert any(w.value.startswith(asked) for w in at.warning)  # the question itself
    ok(at.button(key="consent_yes").click().run())
    ok(at.button(key="btn_save").click().run())
    assert any(
        c.value.startswith(f"{cid} - revision 4 by \\*\\*Eve\\*\\* \\[link\\](http\\://evil) (draft)")
        for c in at.caption
    ), [c.value for c in at.caption]
    ok(at.radio(key="view").set_value("Review & history").run())
    assert at.markdown[0].value.startswith(r"**Status: draft** (revision 4 by \*\*Eve\*\* \[link\](http\://evil) at ")
    history_table = at.dataframe[0].value  # a table shows its cells as they are: nothing to escape
    assert list(history_table["who"])[:2] == [eve, "Rita"]
    assert history_table["comment"].iloc[1] == f"sent back: {comment}"


def test_a_new_dance_takes_the_name_given(demo, monkeypatch):
    at = open_app(demo.root, monkeypatch, "screens/annotate.py", who="Ana")
    at.selectbox(key="track").select("demo-waltz").run()
    at.selectbox(key="dance").select("+ new dance").run()
    at.text_input(key="new_name").input("Waltz\x1b[31m").run()
    ok(at.button(key="create_dance").click().run())
    assert any("holds control characters" in e.value for e in at.error)  # refused, nothing written
    assert "Waltz\x1b[31m" not in set(latest(demo.read("choreographies"))["name"])
    at.text_input(key="new_name").input("Waltz, second verse").run()
    ok(at.button(key="create_dance").click().run())
    cid = at.selectbox(key="dance").value
    row = cur(demo, cid)[0]
    assert row["name"] == "Waltz, second verse" and cid.startswith("DANCE_W_demo-waltz_Ana")
    assert at.selectbox(key="dance").format_func(cid).startswith(f"Waltz, second verse ({cid}) - by Ana")
    at.selectbox(key="dance").select("+ new dance").run()
    at.text_input(key="new_name").input("Waltz, second verse").run()
    ok(at.button(key="create_dance").click().run())
    assert any("already called" in e.value for e in at.error)


def test_submit_from_review_and_history_with_a_comment(demo, monkeypatch):
    at = new_waltz(demo, monkeypatch, "Ana")
    cid = at.selectbox(key="dance").value
    at.sidebar.toggle(key="autosave").set_value(False).run()
    ok(at.button(key="btn_nil").click().run())  # an unsaved edit: it goes in with the submission
    ok(at.radio(key="view").set_value("Review & history").run())
    assert any("unsaved edits go in" in c.value for c in at.caption)
    at.text_input(key="submit_comment").input("the chorus is new").run()
    ok(at.button(key="review_submit").click().run())
    row, specs = cur(demo, cid)
    assert row["status"] == "submitted" and row["comment"] == "the chorus is new" and len(specs) == 2
    assert not [b for b in at.button if b.key == "review_submit"]  # submitted: nothing to submit again
