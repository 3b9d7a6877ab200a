"""AppTest: signing in on a dataset with accounts; who every write is recorded as; what each role is offered; a
dataset without accounts as before."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from argon2 import PasswordHasher
from argon2.profiles import CHEAPEST
from streamlit.testing.v1 import AppTest

from choreo.annotator import session
from choreo.annotator.views.review import decide
from choreo.dataset import accounts
from choreo.dataset.accounts import PermissionDenied, add_account, get_account, session_of, sign_in, sign_out
from choreo.dataset.annotation import new_dance, submit
from choreo.dataset.choreography import StepSpec, history, latest
from choreo.dataset.music.pipeline import load_grid, save_corrected_grid

APP = str(Path(__file__).resolve().parents[2] / "annotator" / "app.py")
PW = {"Ada": "admin-pass-1", "Ana": "annot-pass-1", "Rita": "review-pass-1"}
WALTZ = "demo-waltz"


@pytest.fixture(autouse=True)
def _cheap_hashes(monkeypatch):
    monkeypatch.setattr(accounts, "HASHER", PasswordHasher.from_parameters(CHEAPEST))


@pytest.fixture
def ds(demo):
    """The demo with an admin (Ada), an annotator (Ana) and a reviewer (Rita)."""
    add_account(demo, "Ada", "admin", PW["Ada"])
    admin = sign_in(demo, "Ada", PW["Ada"], client="cli")
    add_account(demo, "Ana", "annotator", PW["Ana"], by=admin)
    add_account(demo, "Rita", "reviewer", PW["Rita"], by=admin)
    sign_out(demo, admin)
    return demo


def ok(at: AppTest) -> AppTest:
    assert not at.exception, [e.message for e in at.exception]
    return at


def texts(at: AppTest) -> str:
    parts = [m.value for m in at.markdown] + [c.value for c in at.caption] + [m.value for m in at.sidebar.markdown]
    parts += [x.value for x in at.info] + [x.value for x in at.error] + [x.value for x in at.title]
    return "\n".join(str(p) for p in parts)


def on_sign_in(at: AppTest) -> bool:
    return any(t.key == "sign_in_name" for t in at.text_input)


def attempt(at: AppTest, name: str, password: str) -> AppTest:
    at.text_input(key="sign_in_name").input(name)
    at.text_input(key="sign_in_password").input(password)
    (go,) = [b for b in at.button if b.label == "Sign in"]
    return ok(go.click().run())


def open_app(ds, monkeypatch, who: str | None = None, page: str | None = None, query: dict | None = None) -> AppTest:
    monkeypatch.setattr(sys, "argv", ["app.py", str(ds.root)])
    at = AppTest.from_file(APP, default_timeout=60)
    for k, v in (query or {}).items():
        at.query_params[k] = v
    ok(at.run())
    if who is not None:
        assert on_sign_in(at)
        attempt(at, who, PW[who])
        assert not on_sign_in(at), texts(at)
    if page:
        ok(at.switch_page(page).run())
    return at


def signed_in_session(at: AppTest) -> accounts.SessionToken:
    return at.session_state["_signed_in"]


def waltz_dance(at: AppTest) -> str:
    """Create a dance on the Waltz in the Annotate page ``at``; returns its id."""
    at.selectbox(key="track").select(WALTZ).run()
    at.selectbox(key="dance").select("+ new dance").run()
    ok(at.button(key="create_dance").click().run())
    return str(at.selectbox(key="dance").value)


def submitted_by(ds, who: str) -> str:
    """A Waltz dance ``who`` created and submitted through the dataset layer, in a command-line session."""
    s = sign_in(ds, who, PW[who], client="cli")
    grid = load_grid(ds, WALTZ)[1].times_s
    specs = (StepSpec("W-0-1", 1),)
    row = new_dance(ds, WALTZ, "", grid, 0, specs, actor=s)
    submit(ds, row.choreography_id, 1, specs, "", actor=s)
    sign_out(ds, s)
    return row.choreography_id


def review_page(ds, monkeypatch, who: str, cid: str) -> AppTest:
    at = open_app(ds, monkeypatch, who, "screens/annotate.py")
    at.selectbox(key="track").select(WALTZ).run()
    at.selectbox(key="dance").select(cid).run()
    return ok(at.radio(key="view").set_value("Review & history").run())


def has_button(at: AppTest, key: str) -> bool:
    return any(b.key == key for b in at.button)


def current(ds, cid: str):
    return latest(ds.read("choreographies")).set_index("choreography_id").loc[cid]


def test_every_page_waits_for_a_sign_in(ds, monkeypatch):
    at = open_app(ds, monkeypatch)
    assert on_sign_in(at) and "Sign in" in texts(at)
    assert not any(t.key == "annotator" for t in at.sidebar.text_input)  # no typed name box
    at.switch_page("screens/annotate.py").run()
    assert on_sign_in(at) and not any(s.key == "track" for s in at.selectbox)


def test_a_wrong_password_is_refused_and_counted(ds, monkeypatch):
    at = open_app(ds, monkeypatch)
    attempt(at, "Ana", "not-her-password")
    assert on_sign_in(at)
    assert [e.value for e in at.error] == ["Wrong account name or password."]
    assert get_account(ds, "Ana").failed_attempts == 1
    attempt(at, "Nobody", "not-a-password")  # an unknown name reads the same
    assert [e.value for e in at.error] == ["Wrong account name or password."]


def test_a_locked_account_says_until_when(ds, monkeypatch):
    at = open_app(ds, monkeypatch)
    for _ in range(accounts.MAX_FAILED_ATTEMPTS):
        attempt(at, "Ana", "not-her-password")
    until = time.strftime("%H:%M", time.localtime(get_account(ds, "Ana").locked_until_s))
    assert f"locked after too many wrong passwords, until {until}" in at.error[0].value
    attempt(at, "Ana", PW["Ana"])  # the right password does not open a locked account
    assert on_sign_in(at) and "locked" in at.error[0].value


def test_the_right_password_signs_in_and_the_sidebar_shows_the_account(ds, monkeypatch):
    at = open_app(ds, monkeypatch, "Rita")
    s = signed_in_session(at)
    assert s.account.name == "Rita" and s.session_id.startswith("app-") and session_of(ds, s.token) is not None
    assert "Signed in as **Rita** (reviewer)" in texts(at)
    assert get_account(ds, "Rita").failed_attempts == 0
    assert not any(t.key == "annotator" for t in at.sidebar.text_input)


def test_sign_out_returns_to_the_sign_in(ds, monkeypatch):
    at = open_app(ds, monkeypatch, "Ana", "screens/annotate.py")
    s = signed_in_session(at)
    ok(at.sidebar.button(key="sign_out").click().run())
    assert on_sign_in(at) and "Signed out." in texts(at)
    assert session_of(ds, s.token) is None


def test_an_expired_session_returns_to_the_sign_in(ds, monkeypatch):
    at = open_app(ds, monkeypatch, "Ana", "screens/annotate.py")
    later = time.time() + accounts.SESSION_TTL_S + 60
    monkeypatch.setattr(accounts, "_now_s", lambda: later)
    ok(at.run())
    assert on_sign_in(at) and "has ended" in texts(at)


def test_a_disabled_account_is_signed_out_at_the_next_run(ds, monkeypatch):
    at = open_app(ds, monkeypatch, "Ana", "screens/annotate.py")
    admin = sign_in(ds, "Ada", PW["Ada"], client="cli")
    accounts.set_disabled(ds, "Ana", True, by=admin)
    ok(at.run())
    assert on_sign_in(at)
    attempt(at, "Ana", PW["Ana"])
    assert "disabled" in at.error[0].value


def test_a_name_in_the_address_changes_nothing(ds, monkeypatch):
    at = open_app(ds, monkeypatch, "Ana", "screens/annotate.py", query={"annotator": "Mallory"})
    assert "Signed in as **Ana** (annotator)" in texts(at)
    assert "Mallory" not in texts(at)
    cid = waltz_dance(at)
    assert current(ds, cid)["annotator"] == "Ana"
    assert "annotator" not in at.query_params  # the address no longer names anyone


def test_an_annotator_saves_and_submits_under_the_account(ds, monkeypatch):
    at = open_app(ds, monkeypatch, "Ana", "screens/annotate.py")
    sid = signed_in_session(at).session_id
    cid = waltz_dance(at)
    at.selectbox(key="palette_cau").select("W-0-1").run()
    at.number_input(key="at_beat").set_value(0).run()
    ok(at.button(key="btn_place").click().run())  # a burst, kept in Ana's working copy
    ok(at.button(key="btn_submit").click().run())
    h = history(ds, cid)
    assert list(h["annotator"]) == ["Ana", "Ana"] and list(h["session_id"]) == [sid, sid]
    assert list(h["status"]) == ["draft", "submitted"]


def test_autosave_bursts_are_kept_under_the_account(ds, monkeypatch):
    monkeypatch.setenv("CHOREO_BURST_IDLE_S", "3600")
    from choreo.dataset.annotation import read_working_copy

    at = open_app(ds, monkeypatch, "Ana", "screens/annotate.py")
    cid = waltz_dance(at)
    at.selectbox(key="palette_cau").select("W-0-1").run()
    ok(at.button(key="btn_place").click().run())
    assert read_working_copy(ds, cid, "Ana") is not None
    ok(at.switch_page("screens/tracks.py").run())  # leaving Annotate ends the burst: one revision, Ana's
    h = history(ds, cid)
    assert len(h) == 2 and h.iloc[-1]["annotator"] == "Ana" and str(h.iloc[-1]["session_id"]).startswith("app-")


def test_an_annotator_gets_no_review_buttons_and_a_crafted_review_is_refused(ds, monkeypatch):
    cid = submitted_by(ds, "Ada")
    at = review_page(ds, monkeypatch, "Ana", cid)
    assert not has_button(at, "review_True") and not has_button(at, "review_False")
    assert "Ana is signed in as an annotator" in texts(at)
    ctx = session.SaveContext("Ana", None, None, actor=signed_in_session(at))
    with pytest.raises(PermissionDenied, match="Ana is an annotator and may not review"):
        decide(ds, cid, 2, ctx, True, "")
    assert current(ds, cid)["status"] == "submitted"


def test_a_reviewer_approves_someone_elses_submission(ds, monkeypatch):
    cid = submitted_by(ds, "Ana")
    at = review_page(ds, monkeypatch, "Rita", cid)
    sid = signed_in_session(at).session_id
    ok(at.button(key="review_True").click().run())
    row = current(ds, cid)
    assert (row["status"], row["annotator"], row["session_id"]) == ("approved", "Rita", sid)


def test_a_reviewer_cannot_approve_their_own_dance(ds, monkeypatch):
    cid = submitted_by(ds, "Rita")
    at = review_page(ds, monkeypatch, "Rita", cid)
    assert not has_button(at, "review_True")
    ctx = session.SaveContext("Rita", None, None, actor=signed_in_session(at))
    with pytest.raises(PermissionDenied, match="Rita"):
        decide(ds, cid, 2, ctx, True, "")
    assert current(ds, cid)["status"] == "submitted"


def test_a_reviewer_who_edited_a_dance_gets_no_approve_button(ds, monkeypatch):
    cid = submitted_by(ds, "Ana")
    rita = sign_in(ds, "Rita", PW["Rita"], client="cli")
    grid = load_grid(ds, WALTZ)[1].times_s
    from choreo.dataset.annotation import save_draft

    save_draft(ds, cid, 2, (StepSpec("W-0-1", 2),), "", "longer", grid, 0, actor=rita)
    ana = sign_in(ds, "Ana", PW["Ana"], client="cli")
    submit(ds, cid, 3, (StepSpec("W-0-1", 2),), "", actor=ana)
    at = review_page(ds, monkeypatch, "Rita", cid)
    assert not has_button(at, "review_True") and "Rita wrote revision 3 of this dance" in texts(at)


def test_tracks_and_library_controls_are_for_admins(ds, monkeypatch):
    at = open_app(ds, monkeypatch, "Ana")  # Tracks
    assert not at.get("file_uploader") and "need an admin account" in texts(at)
    lib = open_app(ds, monkeypatch, "Ana", "screens/library.py")
    assert not lib.get("file_uploader")
    admin = open_app(ds, monkeypatch, "Ada")
    assert admin.get("file_uploader")
    ana = signed_in_session(at)
    grid = load_grid(ds, WALTZ)[1]
    with pytest.raises(PermissionDenied, match="Ana is an annotator and may not add or change tracks"):
        save_corrected_grid(ds, WALTZ, grid, actor=ana)


def test_a_dataset_without_accounts_works_as_before(demo, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["app.py", str(demo.root)])
    at = AppTest.from_file(APP, default_timeout=60)
    ok(at.run())
    assert not on_sign_in(at)
    assert any("No accounts: anyone at this computer can act under any name" in c.value for c in at.sidebar.caption)
    at.switch_page("screens/annotate.py").run()
    ok(at.sidebar.text_input(key="annotator").input("Ana").run())
    cid = waltz_dance(at)
    row = current(demo, cid)
    assert row["annotator"] == "Ana" and pd.isna(row["session_id"])


def test_off_loopback_accounts_replace_the_access_token(ds, demo_template, tmp_path, monkeypatch):
    """gate.py (what ``choreo annotate --address 0.0.0.0`` serves): a dataset with accounts shows its sign-in to a
    tab without the token; one without accounts still asks for the token."""
    import shutil

    from choreo.annotator.launch import TOKEN_ENV

    gate = str(Path(APP).parent / "gate.py")
    monkeypatch.setenv(TOKEN_ENV, "the-token")
    monkeypatch.setattr(sys, "argv", ["gate.py", str(ds.root)])
    at = ok(AppTest.from_file(gate, default_timeout=60).run())
    assert on_sign_in(at) and not at.error
    bare = tmp_path / "bare"
    shutil.copytree(demo_template, bare)
    monkeypatch.setattr(sys, "argv", ["gate.py", str(bare)])
    at = AppTest.from_file(gate, default_timeout=60).run()
    assert not on_sign_in(at) and "needs an access token" in at.error[0].value
