"""Accounts, roles and sessions: who may write which revision, at the dataset layer."""

from __future__ import annotations

import hashlib
import json
import stat

import pyarrow.parquet as pq
import pytest
from argon2 import PasswordHasher
from argon2.profiles import CHEAPEST

from choreo.dataset import accounts
from choreo.dataset.accounts import (
    LOCK_S,
    MAX_FAILED_ATTEMPTS,
    PermissionDenied,
    SignInRefused,
    account_of,
    add_account,
    change_password,
    get_account,
    has_accounts,
    session_of,
    set_disabled,
    sign_in,
    sign_out,
)
from choreo.dataset.annotation import new_dance, review, save_draft, submit
from choreo.dataset.choreography import (
    StepSpec,
    content_authors,
    create_choreography,
    history,
    restore_revision,
    save_revision,
)
from choreo.dataset.demo import DEMO_TRACKS, beat_times_s
from choreo.dataset.store import DatasetError
from choreo.dataset.validate import validate

W = DEMO_TRACKS[0]
SPECS = (StepSpec("NIL", 1), StepSpec("W-0-1", 6))
EDITED = (StepSpec("NIL", 1), StepSpec("W-0-1", 6), StepSpec("W-1-1", 3))
PASSWORDS = {
    "Ada": "ada-secret-1",
    "Al": "al-secret-22",
    "Rita": "rita-secret-3",
    "Rex": "rex-secret-44",
    "Ana": "ana-secret-5",
    "Bo": "bo-secret-666",
}
ROLES = {"Ada": "admin", "Al": "admin", "Rita": "reviewer", "Rex": "reviewer", "Ana": "annotator", "Bo": "annotator"}


@pytest.fixture(autouse=True)
def cheap_hashes(monkeypatch):
    """argon2id at its cheapest: the file and the checks are the same, without 64 MiB and 0.5 s per hash."""
    monkeypatch.setattr(accounts, "HASHER", PasswordHasher.from_parameters(CHEAPEST))


class Clock:
    def __init__(self, t_s: float = 1_900_000_000.0):
        self.t_s = t_s

    def __call__(self) -> float:
        return self.t_s


@pytest.fixture
def clock(monkeypatch) -> Clock:
    c = Clock()
    monkeypatch.setattr(accounts, "_now_s", c)
    return c


@pytest.fixture
def team(demo):
    """The demo dataset with two admins, two reviewers and two annotators."""
    add_account(demo, "Ada", "admin", PASSWORDS["Ada"])
    ada = sign_in(demo, "Ada", PASSWORDS["Ada"])
    for name in ("Al", "Rita", "Rex", "Ana", "Bo"):
        add_account(demo, name, ROLES[name], PASSWORDS[name], by=ada)
    sign_out(demo, ada)
    return demo


def session(ds, name):
    return sign_in(ds, name, PASSWORDS[name])


def bo_submitted(ds) -> tuple[str, int]:
    """A dance Bo created and submitted: (choreography_id, its current revision)."""
    bo = session(ds, "Bo")
    cid = new_dance(ds, W.track_id, "", beat_times_s(W), 0, SPECS, actor=bo).choreography_id
    return cid, submit(ds, cid, 1, SPECS, "", actor=bo)


# -- the role matrix ----------------------------------------------------------------

ACTIONS = ("create", "edit", "restore", "submit", "approve", "send_back", "manage_accounts")


def do(ds, action: str, actor, cid: str, rev: int):
    if action == "create":
        return new_dance(ds, W.track_id, "", beat_times_s(W), 2, SPECS, actor=actor)
    if action == "edit":
        return save_draft(ds, cid, rev, EDITED, "", "add W-1-1", actor=actor)
    if action == "restore":
        return restore_revision(ds, cid, rev, 1, "", actor=actor)
    if action == "submit":
        return submit(ds, cid, rev, EDITED, "", actor=actor)
    if action == "approve":
        return review(ds, cid, rev, "", True, actor=actor)
    if action == "send_back":
        return review(ds, cid, rev, "", False, "end on the downbeat", actor=actor)
    return add_account(ds, "Newcomer", "annotator", "new-secret-7", by=actor)


ALLOWED = {
    "Ana": {"create", "edit", "restore", "submit"},
    "Rita": {"create", "edit", "restore", "submit", "approve", "send_back"},
    "Ada": set(ACTIONS),
    "import:label-studio": {"create", "edit"},
    "model:choreonet": {"create", "edit"},
    None: set(),
}
REFUSAL = {  # what the refusal names: the account, its role, the action (or that a sign-in is needed)
    "Ana": {
        "approve": "Ana is an annotator and may not review",
        "send_back": "Ana is an annotator and may not review",
        "manage_accounts": "Ana is an annotator and may not manage accounts",
    },
    "Rita": {"manage_accounts": "Rita is a reviewer and may not manage accounts: that needs the role admin"},
    "import:label-studio": {"*": "import:label-studio cannot .*: imports and models write drafts only"},
    "model:choreonet": {"*": "model:choreonet cannot .*: imports and models write drafts only"},
    None: {"*": "has accounts: only a signed-in account of the role .* may"},
}
CASES = [(who, action, action in ALLOWED[who]) for who in ALLOWED for action in ACTIONS]


@pytest.mark.parametrize(("who", "action", "allowed"), CASES, ids=[f"{w}-{a}" for w, a, _ in CASES])
def test_every_role_and_action(team, who, action, allowed):
    cid, rev = bo_submitted(team)
    actor = session(team, who) if who in PASSWORDS else who
    before = team.manifest().revision
    if allowed:
        do(team, action, actor, cid, rev)
        if action == "manage_accounts":  # the accounts file is no table: the dataset's revision stays
            assert get_account(team, "Newcomer").role == "annotator"
        else:
            assert team.manifest().revision == before + 1
        return
    refusal = REFUSAL[who].get(action) or REFUSAL[who]["*"]
    with pytest.raises(PermissionDenied, match=refusal):
        do(team, action, actor, cid, rev)
    assert team.manifest().revision == before  # nothing written
    assert get_account(team, "Newcomer") is None


def test_a_revision_records_the_account_its_session_and_the_time(team):
    cid, _ = bo_submitted(team)
    rita = session(team, "Rita")
    h = history(team, cid)
    assert list(h["annotator"]) == ["Bo", "Bo"]
    assert h["session_id"].iloc[0] == h["session_id"].iloc[1] and h["session_id"].iloc[0].startswith("app-")
    review(team, cid, 2, "", True, "clean", actor=rita)
    last = history(team, cid).iloc[-1]
    assert (last["annotator"], last["status"], last["session_id"]) == ("Rita", "approved", rita.session_id)
    assert last["created_at"].tzinfo is not None


def test_a_session_cannot_write_under_another_name(team):
    cid, rev = bo_submitted(team)
    with pytest.raises(PermissionDenied, match=r"Ana is signed in; a revision cannot be written under another name"):
        save_draft(team, cid, rev, EDITED, "Bo", "as Bo", actor=session(team, "Ana"))


def test_origins_record_themselves(team):
    row = create_choreography(
        team, "PRED_1", "PRED_1", W.track_id, "model:choreonet", SPECS, start_s=1.0, actor="model:choreonet"
    )
    assert (row.annotator, row.session_id) == ("model:choreonet", "model:choreonet")
    rev = save_draft(team, "PRED_1", 1, EDITED, "Bo Chen", "label-studio task 3", actor="import:label-studio")
    last = history(team, "PRED_1").iloc[-1]
    assert (rev, last["annotator"], last["session_id"]) == (2, "Bo Chen", "import:label-studio")


# -- nobody reviews their own work --------------------------------------------------


def test_nobody_approves_their_own_submission(team):
    rita = session(team, "Rita")
    cid = new_dance(team, W.track_id, "", beat_times_s(W), 0, SPECS, actor=rita).choreography_id
    rev = submit(team, cid, 1, SPECS, "", actor=rita)
    with pytest.raises(PermissionDenied, match="Rita submitted this revision; another person reviews it"):
        review(team, cid, rev, "", True, actor=rita)
    with pytest.raises(PermissionDenied, match="Rita wrote revisions 1, 2 of this dance"):  # going round review()
        save_revision(team, cid, rev, SPECS, "", status="approved", comment="approved", actor=rita)
    assert review(team, cid, rev, "", True, actor=session(team, "Rex")) == rev + 1


def test_a_reviewer_who_edited_the_dance_does_not_review_it(team):
    cid, rev = bo_submitted(team)
    rita, bo = session(team, "Rita"), session(team, "Bo")
    rev = save_draft(team, cid, rev, EDITED, "", "tightened the ending", actor=rita)  # a colleague's dance: allowed
    rev = submit(team, cid, rev, EDITED, "", actor=bo)
    with pytest.raises(PermissionDenied, match="Rita wrote revision 3 of this dance; a reviewer who did not"):
        review(team, cid, rev, "", True, actor=rita)
    assert history(team, cid).iloc[-1]["status"] == "submitted"  # nothing written
    assert content_authors(team.read("choreographies"), team.read("steps"), cid) == {"bo": [1, 2, 4], "rita": [3]}


def test_sending_back_is_no_authorship_the_same_reviewer_approves_the_rework(team):
    cid, rev = bo_submitted(team)
    rita, bo = session(team, "Rita"), session(team, "Bo")
    rev = review(team, cid, rev, "", False, "end on the downbeat", actor=rita)
    rev = submit(team, cid, save_draft(team, cid, rev, EDITED, "", "ending", actor=bo), EDITED, "", actor=bo)
    assert review(team, cid, rev, "", True, actor=rita) == rev + 1
    assert list(history(team, cid)["annotator"]) == ["Bo", "Bo", "Rita", "Bo", "Bo", "Rita"]


def test_an_admin_reviews_under_the_same_rule_and_no_dance_starts_approved(team):
    ada = session(team, "Ada")
    with pytest.raises(PermissionDenied, match="a new dance starts as a draft"):
        create_choreography(team, "X1", "X1", W.track_id, "", SPECS, start_s=1.0, status="approved", actor=ada)
    cid = new_dance(team, W.track_id, "", beat_times_s(W), 0, SPECS, actor=ada).choreography_id
    rev = submit(team, cid, 1, SPECS, "", actor=ada)
    with pytest.raises(PermissionDenied, match="Ada submitted this revision"):
        review(team, cid, rev, "", True, actor=ada)
    review(team, cid, rev, "", True, actor=session(team, "Al"))


def test_a_name_typed_before_accounts_counts_as_the_account(demo):
    """History written under a typed name before the accounts existed is that person's: 'rita' is Rita."""
    cid = new_dance(demo, W.track_id, "rita", beat_times_s(W), 0, SPECS).choreography_id
    rev = submit(demo, cid, 1, SPECS, "Bo")
    add_account(demo, "Rita", "admin", PASSWORDS["Rita"])
    with pytest.raises(PermissionDenied, match="Rita wrote revision 1 of this dance"):
        review(demo, cid, rev, "", True, actor=session(demo, "Rita"))


# -- accounts, passwords, sign-in ------------------------------------------------------


def test_the_file_holds_no_password_nor_token_and_only_its_owner_reads_it(team):
    s = session(team, "Ana")
    raw = team.accounts_path.read_bytes()
    for pw in PASSWORDS.values():
        assert pw.encode() not in raw
    assert s.token.encode() not in raw
    assert hashlib.sha256(s.token.encode()).hexdigest().encode() in raw  # the token's hash is what is kept
    body = json.loads(raw)
    assert all(a["password_hash"].startswith("$argon2id$") for a in body["accounts"])
    assert stat.S_IMODE(team.accounts_path.stat().st_mode) == 0o600


def test_accounts_are_in_no_table_card_or_export(team, tmp_path):
    from choreo.dataset.recipes.choreonet import export_release

    assert "accounts" not in json.dumps(team.manifest().to_json())
    assert "accounts" not in team.card_text()
    out = tmp_path / "release"
    export_release(team, out, copy_media=False)
    files = [p for p in out.rglob("*") if p.is_file()]
    assert files and not any("accounts" in p.name for p in files)
    assert not any(b"argon2" in p.read_bytes() for p in files)


def test_wrong_passwords_are_counted_then_lock_the_account_for_a_while(team, clock):
    for n in range(1, MAX_FAILED_ATTEMPTS):
        with pytest.raises(SignInRefused, match="^wrong account name or password$") as e:
            sign_in(team, "Ana", "not-her-password")
        assert e.value.reason == "credentials" and e.value.attempts_left == MAX_FAILED_ATTEMPTS - n
        assert get_account(team, "Ana").failed_attempts == n  # kept in the file
    with pytest.raises(SignInRefused, match=r"account Ana is locked after 5 wrong passwords, until 2030-") as e:
        sign_in(team, "Ana", "not-her-password")
    assert e.value.reason == "locked" and e.value.locked_until_s == clock.t_s + LOCK_S
    assert get_account(team, "Ana").state(clock.t_s) == "locked"
    clock.t_s += LOCK_S - 1
    with pytest.raises(SignInRefused, match="is locked"):  # the right password does not open a locked account
        session(team, "Ana")
    clock.t_s += 2
    assert session(team, "Ana").account.name == "Ana"
    assert get_account(team, "Ana").failed_attempts == 0


def test_a_right_password_resets_the_count_and_an_unknown_name_reads_as_a_wrong_password(team):
    for _ in range(3):
        with pytest.raises(SignInRefused):
            sign_in(team, "Bo", "nope-nope-nope")
    session(team, "Bo")
    assert get_account(team, "Bo").failed_attempts == 0
    with pytest.raises(SignInRefused, match="^wrong account name or password$") as e:
        sign_in(team, "Nobody", "whatever-123")
    assert e.value.reason == "credentials" and e.value.attempts_left is None


def test_a_session_expires(team, clock):
    s = sign_in(team, "Ana", PASSWORDS["Ana"], ttl_s=3600)
    assert account_of(team, s.token).name == "Ana"
    cid = new_dance(team, W.track_id, "", beat_times_s(W), 0, SPECS, actor=s).choreography_id
    clock.t_s += 3601
    assert session_of(team, s.token) is None and account_of(team, s.token) is None
    with pytest.raises(PermissionDenied, match="the session of Ana has ended"):
        save_draft(team, cid, 1, EDITED, "", "late", actor=s)
    session(team, "Bo")  # the next write drops expired sessions from the file
    assert s.session_id not in team.accounts_path.read_text()


def test_signing_out_ends_the_session(team):
    s = session(team, "Ana")
    assert sign_out(team, s) and not sign_out(team, s.token)
    assert session_of(team, s.token) is None
    assert session_of(team, "made-up-token") is None


def test_disabled_accounts_are_refused_and_their_sessions_end(team):
    ana, ada = session(team, "Ana"), session(team, "Ada")
    assert set_disabled(team, "Ana", True, by=ada).state() == "disabled"
    with pytest.raises(PermissionDenied, match="the session of Ana has ended"):
        new_dance(team, W.track_id, "", beat_times_s(W), 0, SPECS, actor=ana)
    with pytest.raises(SignInRefused, match="account Ana is disabled") as e:
        session(team, "Ana")
    assert e.value.reason == "disabled"
    with pytest.raises(SignInRefused, match="^wrong account name or password$"):  # a wrong one tells nothing more
        sign_in(team, "Ana", "wrong-password")
    set_disabled(team, "Ana", False, by=ada)
    new_dance(team, W.track_id, "", beat_times_s(W), 0, SPECS, actor=session(team, "Ana"))


def test_the_last_admin_stays(team):
    ada = session(team, "Ada")
    set_disabled(team, "Al", True, by=ada)
    with pytest.raises(DatasetError, match="Ada is the last enabled admin"):
        set_disabled(team, "Ada", True, by=ada)


def test_changing_a_password_ends_the_other_sessions(team):
    old, ana = session(team, "Ana"), session(team, "Ana")
    change_password(team, "Ana", "brand-new-secret", by=ana)
    assert session_of(team, ana.token) is not None and session_of(team, old.token) is None
    with pytest.raises(SignInRefused):
        session(team, "Ana")
    sign_in(team, "Ana", "brand-new-secret")
    with pytest.raises(PermissionDenied, match="Bo is an annotator and may not manage accounts"):
        change_password(team, "Ana", "bo-chose-this", by=session(team, "Bo"))
    change_password(team, "Ana", "admin-reset-it", by=session(team, "Ada"))


@pytest.mark.parametrize(
    ("name", "role", "password", "match"),
    [
        ("", "annotator", "long-enough", "needs a name"),
        ("Ana\x1b[31m", "annotator", "long-enough", "control characters"),
        ("Ana\u200bRuiz", "annotator", "long-enough", "control characters"),
        ("x" * 65, "annotator", "long-enough", "at most 64"),
        ("...", "annotator", "long-enough", "no letter or digit"),
        ("model:mine", "annotator", "long-enough", "kept for imports and models"),
        ("IMPORT:x", "annotator", "long-enough", "kept for imports and models"),
        ("  ana  ", "annotator", "long-enough", "account Ana exists already"),
        ("Newcomer", "boss", "long-enough", "unknown role 'boss'"),
        ("Newcomer", "annotator", "short", "8 to 1024 characters"),
        ("Newcomer", "annotator", "tab\tinside", "no control characters"),
        ("Newcomer", "annotator", "        ", "spaces only"),
    ],
)
def test_bad_accounts_are_refused(team, name, role, password, match):
    with pytest.raises(DatasetError, match=match):
        add_account(team, name, role, password, by=session(team, "Ada"))


def test_the_first_account_is_an_admin_and_later_ones_need_one(demo):
    assert not has_accounts(demo)
    with pytest.raises(DatasetError, match="the first is an admin"):
        add_account(demo, "Ana", "annotator", PASSWORDS["Ana"])
    add_account(demo, "Ada", "admin", PASSWORDS["Ada"])
    assert has_accounts(demo)
    with pytest.raises(PermissionDenied, match="only a signed-in account of the role admin may manage accounts"):
        add_account(demo, "Eve", "admin", "eve-secret-1")


def test_a_malformed_accounts_file_is_refused_with_its_name(team):
    team.accounts_path.write_text('{"format_version": 1, "accounts": [{"name": 3}]}')
    with pytest.raises(DatasetError, match=r"accounts.json: not a readable accounts file"):
        has_accounts(team)


# -- a dataset without accounts, and one from before sessions -------------------------------


def test_without_accounts_names_write_as_before(demo):
    cid = new_dance(demo, W.track_id, "Ana Ruiz", beat_times_s(W), 0, SPECS).choreography_id
    rev = submit(demo, cid, 1, SPECS, "Ana Ruiz")
    review(demo, cid, rev, "Rita", True)
    h = history(demo, cid)
    assert list(h["annotator"]) == ["Ana Ruiz", "Ana Ruiz", "Rita"] and h["session_id"].isna().all()
    assert not demo.accounts_path.exists()


def test_a_table_file_from_before_sessions_reads_with_null_sessions_and_validates(demo):
    from tests.dataset.test_typed_columns import _write_raw

    tab = pq.read_table(demo.table_path("choreographies"))
    old = tab.drop_columns(["session_id"])
    _write_raw(demo, "choreographies", old)
    ch = demo.read("choreographies")
    assert "session_id" in ch.columns and ch["session_id"].isna().all()
    assert not [f for f in validate(demo, check_files=False).findings if f.severity == "error"]
    save_revision(demo, "DEMO_W_1", 1, list(SPECS), "alice")
    assert "session_id" in pq.read_schema(demo.table_path("choreographies")).names
    assert len(demo.read("choreographies")) == len(old) + 1


def test_training_records_who_approved_each_dance(team):
    from choreo.baselines.cau.data import current_dances

    cid, rev = bo_submitted(team)
    rita = session(team, "Rita")
    review(team, cid, rev, "", True, actor=rita)
    lineage = {d.choreography_id: d.lineage() for d in current_dances(team, include=())}
    assert lineage[cid]["approved_by"] == "Rita" and lineage[cid]["session_id"] == rita.session_id
    assert lineage["DEMO_W_1"]["approved_by"] == "demo" and lineage["DEMO_W_1"]["session_id"] is None


def test_tracks_grids_and_the_library_need_an_admin_session_when_one_is_given(team, tmp_path):
    """The writers that record no revision check ``actor`` with accounts.require: an admin may, others are refused;
    None (the command line, the folder's owner) is not checked."""
    from choreo.dataset.mocap.clips import add_clip, delete_clip
    from choreo.dataset.music.pipeline import load_grid, save_corrected_grid

    track = str(team.read("tracks")["track_id"].iloc[0])
    grid = load_grid(team, track)[1]
    ana, rita, ada = session(team, "Ana"), session(team, "Rita"), session(team, "Ada")
    for who, role in ((ana, "annotator"), (rita, "reviewer")):
        with pytest.raises(
            PermissionDenied, match=f"{who.account.name} is an? {role} and may not add or change tracks"
        ):
            save_corrected_grid(team, track, grid, actor=who)
        with pytest.raises(PermissionDenied, match="may not change the CAU library"):
            delete_clip(team, "any", actor=who)
    with pytest.raises(PermissionDenied, match="import:label-studio cannot add or change tracks"):
        accounts.require(team, "import:label-studio", "manage_tracks")
    save_corrected_grid(team, track, grid, actor=ada)
    save_corrected_grid(team, track, None)  # the command line: not checked
    clips = team.read("clips")
    if len(clips):
        c = clips.iloc[0]
        add_clip(
            team, "copy", str(c["cau"]), str(c["c3d_id"]), float(c["start_frame"]), float(c["end_frame"]), 1, actor=ada
        )
