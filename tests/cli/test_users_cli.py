"""``choreo users``, ``submit``, ``review``, ``history`` and ``import-steps --as``: passwords from stdin, exit codes."""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys

import pytest
from argon2 import PasswordHasher
from argon2.profiles import CHEAPEST

from choreo.dataset import accounts
from choreo.dataset.choreography import history
from choreo.dataset.store import Dataset
from tests.inprocess import run_cli

PW = {"Ada": "ada-secret-1", "Ana": "ana-secret-5", "Rita": "rita-secret-3", "Bo": "bo-secret-666"}


@pytest.fixture(autouse=True)
def cheap_hashes(monkeypatch):
    monkeypatch.setattr(accounts, "HASHER", PasswordHasher.from_parameters(CHEAPEST))


def choreo(*args, stdin: str = ""):
    """``choreo ARGS`` in this process, with ``stdin`` as its standard input (no terminal: one password a line)."""
    old = sys.stdin
    sys.stdin = io.StringIO(stdin)
    try:
        return run_cli(*args)
    finally:
        sys.stdin = old


def lines(*passwords: str) -> str:
    return "".join(p + "\n" for p in passwords)


@pytest.fixture
def team(demo):
    """The demo dataset with an admin (Ada), an annotator (Ana) and a reviewer (Rita), added at the command line."""
    assert choreo("users", "add", demo.root, "Ada", "--role", "admin", stdin=lines(PW["Ada"])).returncode == 0
    for name, role in (("Ana", "annotator"), ("Rita", "reviewer")):
        r = choreo("users", "add", demo.root, name, "--role", role, "--as", "Ada", stdin=lines(PW["Ada"], PW[name]))
        assert r.returncode == 0, r.stderr
    return demo


def users(ds) -> list[dict]:
    r = choreo("users", "list", ds.root, "--format", "json")
    assert r.returncode == 0
    return json.loads(r.stdout)


def test_users_add_list_disable_enable_passwd(demo):
    r = choreo("users", "list", demo.root)
    assert r.returncode == 0 and "no accounts" in r.stdout and users(demo) == []
    r = choreo("users", "add", demo.root, "Ana", "--role", "annotator", stdin=lines(PW["Ana"]))
    assert r.returncode == 2 and "the first is an admin" in r.stderr
    r = choreo("users", "add", demo.root, "Ada", "--role", "admin", stdin=lines(PW["Ada"]))
    assert (r.returncode, r.stdout.strip()) == (0, f"added account Ada (admin) to {demo.root}")
    r = choreo("users", "add", demo.root, "Ana", "--role", "annotator", stdin=lines(PW["Ana"]))
    assert r.returncode == 2 and "give --as ACCOUNT" in r.stderr
    r = choreo(
        "users", "add", demo.root, "Ana", "--role", "annotator", "--as", "Ada", stdin=lines(PW["Ada"], PW["Ana"])
    )
    assert r.returncode == 0
    r = choreo(
        "users", "add", demo.root, "Eve", "--role", "admin", "--as", "Ana", stdin=lines(PW["Ana"], "eve-secret1")
    )
    assert r.returncode == 2 and "Ana is an annotator and may not manage accounts" in r.stderr
    assert users(demo) == [
        {"name": "Ada", "role": "admin", "state": "active"},
        {"name": "Ana", "role": "annotator", "state": "active"},
    ]
    text = choreo("users", "list", demo.root).stdout.splitlines()
    assert text == ["name  role       state", "Ada   admin      active", "Ana   annotator  active"]

    assert choreo("users", "disable", demo.root, "Ana", "--as", "Ada", stdin=lines(PW["Ada"])).returncode == 0
    assert users(demo)[1]["state"] == "disabled"
    r = choreo("submit", demo.root, "DEMO_W_1", "--as", "Ana", stdin=lines(PW["Ana"]))
    assert r.returncode == 2 and "account Ana is disabled" in r.stderr
    assert choreo("users", "enable", demo.root, "Ana", "--as", "Ada", stdin=lines(PW["Ada"])).returncode == 0
    assert users(demo)[1]["state"] == "active"

    r = choreo("users", "passwd", demo.root, "Ana", stdin=lines(PW["Ana"], "ana-new-secret"))  # her own, as herself
    assert r.returncode == 0 and "changed the password of Ana" in r.stdout
    r = choreo("users", "passwd", demo.root, "Ana", stdin=lines(PW["Ana"], "another-one-1"))
    assert r.returncode == 2 and "wrong account name or password" in r.stderr
    r = choreo("users", "passwd", demo.root, "Ana", "--as", "Ada", stdin=lines(PW["Ada"], "reset-by-ada"))
    assert r.returncode == 0
    raw = demo.accounts_path.read_text()
    for pw in (*PW.values(), "ana-new-secret", "reset-by-ada"):
        assert pw not in raw


def test_a_password_is_never_an_argument_and_missing_stdin_is_said(demo):
    r = choreo("users", "add", demo.root, "Ada", "--role", "admin", "--password", "ada-secret-1")
    assert r.returncode == 2
    r = choreo("users", "add", demo.root, "Ada", "--role", "admin", stdin="")
    assert r.returncode == 2 and "no password on stdin" in r.stderr and not demo.accounts_path.exists()
    r = choreo("users", "add", demo.root, "Ada", "--role", "admin", stdin="short\n")
    assert r.returncode == 2 and "8 to 1024 characters" in r.stderr


def test_submit_and_review_on_someones_behalf(team, tmp_path):
    ds, steps = team.root, tmp_path / "steps.txt"
    assert choreo("export-steps", ds, "DEMO_W_1", "-o", steps).returncode == 0
    r = choreo("import-steps", ds, "DEMO_W_1", steps, "--annotator", "Ana")
    assert r.returncode == 2 and "has accounts: to import steps, give --as ACCOUNT" in r.stderr
    r = choreo("import-steps", ds, "DEMO_W_1", steps, "--as", "Ana", stdin=lines(PW["Ana"]))
    assert r.returncode == 0 and "revision 2 by Ana" in r.stdout

    r = choreo("submit", ds, "DEMO_W_1", stdin="")
    assert r.returncode == 2 and "give --as ACCOUNT" in r.stderr
    r = choreo("submit", ds, "DEMO_W_1", "--as", "Ana", "--comment", "ready", stdin=lines(PW["Ana"]))
    assert (r.returncode, r.stdout.strip()) == (0, "DEMO_W_1: revision 3 submitted for review by Ana")

    r = choreo("review", ds, "DEMO_W_1", "--approve", "--as", "Ana", stdin=lines(PW["Ana"]))
    assert r.returncode == 2 and "Ana is an annotator and may not review" in r.stderr
    r = choreo("review", ds, "DEMO_W_1", "--approve", "--as", "Rita", stdin=lines("not-the-password"))
    assert r.returncode == 2 and "wrong account name or password" in r.stderr
    r = choreo("review", ds, "DEMO_W_1", "--send-back", "--as", "Rita", stdin=lines(PW["Rita"]))
    assert r.returncode == 2 and "say what to change" in r.stderr
    r = choreo(
        "review", ds, "DEMO_W_1", "--send-back", "--as", "Rita", "--comment", "end on 1", stdin=lines(PW["Rita"])
    )
    assert (r.returncode, r.stdout.strip()) == (0, "DEMO_W_1: revision 4 sent back to draft by Rita")
    assert choreo("submit", ds, "DEMO_W_1", "--as", "Ana", stdin=lines(PW["Ana"])).returncode == 0
    r = choreo("review", ds, "DEMO_W_1", "--approve", "--as", "Rita", stdin=lines(PW["Rita"]))
    assert (r.returncode, r.stdout.strip()) == (0, "DEMO_W_1: revision 6 approved by Rita")
    assert "Traceback" not in r.stderr

    h = history(team, "DEMO_W_1")
    assert list(h["annotator"]) == ["demo", "Ana", "Ana", "Rita", "Ana", "Rita"]
    assert h["session_id"].isna().iloc[0]
    assert all(s.startswith("cli-") for s in h["session_id"].iloc[1:])
    assert len(set(h["session_id"].iloc[1:])) == 5  # one session per command, signed out after it
    assert "cli-" not in team.accounts_path.read_text()  # none left open


def test_nobody_reviews_their_own_submission_at_the_command_line(team, tmp_path):
    ds, steps = team.root, tmp_path / "steps.txt"
    choreo("export-steps", ds, "DEMO_W_1", "-o", steps)
    assert choreo("import-steps", ds, "DEMO_W_1", steps, "--as", "Rita", stdin=lines(PW["Rita"])).returncode == 0
    assert choreo("submit", ds, "DEMO_W_1", "--as", "Rita", stdin=lines(PW["Rita"])).returncode == 0
    r = choreo("review", ds, "DEMO_W_1", "--approve", "--as", "Rita", stdin=lines(PW["Rita"]))
    assert r.returncode == 2 and "Rita submitted this revision; another person reviews it" in r.stderr
    r = choreo("review", ds, "DEMO_W_1", "--approve", "--as", "Ada", stdin=lines(PW["Ada"]))
    assert r.returncode == 0


def test_history_shows_who_when_session_and_comment(team):
    assert choreo("submit", team.root, "DEMO_R_1", stdin="").returncode == 2
    r = choreo("history", team.root, "DEMO_W_1", "--format", "json")
    (row,) = json.loads(r.stdout)
    assert row["revision"] == 1 and row["status"] == "approved" and row["who"] == "demo"
    assert row["session"] is None and row["comment"] == "built-in demo" and row["when"].endswith("Z")
    r = choreo("history", team.root, "DEMO_W_1")
    out = r.stdout.splitlines()
    assert out[0] == "DEMO_W_1 (DEMO_W_1, track demo-waltz), created by demo"
    assert out[1].split() == ["rev", "status", "who", "when", "session", "comment"]
    assert out[2].split()[:3] == ["1", "approved", "demo"] and out[2].split()[4] == "-"
    r = choreo("history", team.root, "NO_SUCH_DANCE")
    assert r.returncode == 2 and "no dance 'NO_SUCH_DANCE'" in r.stderr


def test_without_accounts_as_is_the_name_and_imports_record_their_tool(demo, tmp_path):
    steps = tmp_path / "steps.txt"
    choreo("export-steps", demo.root, "DEMO_W_1", "-o", steps)
    assert choreo("import-steps", demo.root, "DEMO_W_1", steps, "--annotator", "Ana Ruiz").returncode == 0
    r = choreo("submit", demo.root, "DEMO_W_1")
    assert r.returncode == 2 and "say who is to submit: --as NAME" in r.stderr
    assert choreo("submit", demo.root, "DEMO_W_1", "--as", "Ana Ruiz").returncode == 0
    r = choreo("review", demo.root, "DEMO_W_1", "--approve", "--as", "ana  ruiz")
    assert r.returncode == 2 and "another person reviews it" in r.stderr
    assert choreo("review", demo.root, "DEMO_W_1", "--approve", "--as", "Rita").returncode == 0
    h = json.loads(choreo("history", demo.root, "DEMO_W_1", "--format", "json").stdout)
    assert [(x["who"], x["session"]) for x in h] == [
        ("demo", None),
        ("Ana Ruiz", "import:audacity"),
        ("Ana Ruiz", None),
        ("Rita", None),
    ]
    assert not demo.accounts_path.exists()


def test_the_real_process_exits_2_without_a_traceback(team):
    env = {**os.environ, "CHOREO_DEBUG": ""}
    r = subprocess.run(
        [sys.executable, "-m", "choreo", "review", str(team.root), "DEMO_W_1", "--approve", "--as", "Ana"],
        input=lines(PW["Ana"]),
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert r.returncode == 2 and "Ana is an annotator and may not review" in r.stderr and "Traceback" not in r.stderr


def test_the_release_keeps_its_history_with_a_first_admin(release_ds, tmp_path):
    """The real release's import, its tables copied: every dance's history reads the same after the first admin."""
    dst = tmp_path / "release"
    dst.mkdir()
    shutil.copy2(release_ds.manifest_path, dst / "dataset.json")
    shutil.copytree(release_ds.root / "tables", dst / "tables")
    ds = Dataset.open(dst)
    before = ds.read("choreographies")
    dance = str(before["choreography_id"].iloc[0])
    shown = choreo("history", dst, dance, "--format", "json").stdout
    validated = choreo("validate", dst, "--no-files").returncode

    r = choreo("users", "add", dst, "Ada", "--role", "admin", stdin=lines(PW["Ada"]))
    assert r.returncode == 0, r.stderr
    assert choreo("users", "list", dst, "--format", "json").stdout.count('"admin"') == 1
    assert choreo("history", dst, dance, "--format", "json").stdout == shown
    assert ds.read("choreographies").equals(before)
    assert choreo("validate", dst, "--no-files").returncode == validated
    assert "accounts" not in (dst / "README.md").read_text()

    # the admin works on a release dance: a draft, a submission, and an approval by another person only
    steps = tmp_path / "steps.txt"
    r = choreo("export-steps", dst, dance, "-o", steps)
    if r.returncode == 0:  # dances on a grid (the release's tracks have no grid until features are computed)
        assert choreo("import-steps", dst, dance, steps, "--as", "Ada", stdin=lines(PW["Ada"])).returncode == 0
    r = choreo("users", "add", dst, "Rita", "--role", "reviewer", "--as", "Ada", stdin=lines(PW["Ada"], PW["Rita"]))
    assert r.returncode == 0
    r = choreo("review", dst, dance, "--approve", "--as", "Rita", stdin=lines(PW["Rita"]))
    assert r.returncode == 2 and "not submitted" in r.stderr  # the release's dances are approved already
    h = json.loads(choreo("history", dst, dance, "--format", "json").stdout)
    assert h[0]["who"] == "choreonet-release" and h[0]["session"] is None
