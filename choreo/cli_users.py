"""``choreo users``, ``submit``, ``review`` and ``history``: accounts, and the review workflow on someone's behalf.

Passwords are never arguments: a terminal asks for them (getpass), otherwise each is one line of stdin, in the
order the command needs them: the ``--as`` account's first, then a new password. In a dataset without accounts,
``--as NAME`` is just the name written, as the app's name field is.
"""

from __future__ import annotations

import argparse
import contextlib
import getpass
import json
import sys
from typing import TYPE_CHECKING, Iterator

from choreo.dataset.store import DatasetError

if TYPE_CHECKING:
    from choreo.dataset.accounts import SessionToken

CLI_SESSION_S = 600.0  # a command's own session: signed out when it ends, expired soon after if it was killed


def read_password(prompt: str, confirm: bool = False) -> str:
    """A password from the terminal (asked twice with ``confirm``), or the next line of stdin when it is no terminal."""
    stdin = sys.stdin
    if stdin is not None and stdin.isatty():
        try:
            pw = getpass.getpass(prompt)
            if confirm and getpass.getpass("the same again: ") != pw:
                raise DatasetError("the two passwords differ; nothing was changed")
        except EOFError:
            raise DatasetError("no password given; nothing was changed") from None
        return pw
    line = stdin.readline() if stdin is not None else ""
    if not line:
        raise DatasetError(
            f"no password on stdin ({prompt.strip().rstrip(':')}): give one line per password, or run the command at "
            "a terminal to be asked"
        )
    return line[:-1].removesuffix("\r") if line.endswith("\n") else line


@contextlib.contextmanager
def acting_as(ds, name: str | None, what: str) -> Iterator[SessionToken | None]:
    """The signed-in session of ``name`` for one command (its password read by :func:`read_password`), signed out
    after; None in a dataset without accounts."""
    from choreo.dataset.accounts import PermissionDenied, has_accounts, sign_in, sign_out

    if not has_accounts(ds):
        yield None
        return
    if not name:
        raise PermissionDenied(
            f"{ds.root} has accounts: to {what}, give --as ACCOUNT (its password is asked, or read from stdin)"
        )
    session = sign_in(ds, name, read_password(f"password of {name}: "), ttl_s=CLI_SESSION_S, client="cli")
    try:
        yield session
    finally:
        sign_out(ds, session)


def _who(session, name: str | None, what: str) -> str:
    if session is not None:
        return session.account.name
    if not name:
        raise DatasetError(f"say who is to {what}: --as NAME")
    return name


# -- users ---------------------------------------------------------------------------


def cmd_users_add(a: argparse.Namespace) -> int:
    from choreo.dataset.accounts import add_account, has_accounts
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    if not has_accounts(ds) and a.as_account:
        raise DatasetError(f"{ds.root} has no accounts yet: the first account is added without --as")
    with acting_as(ds, a.as_account, "add an account") as admin:
        acc = add_account(ds, a.name, a.role, read_password(f"new password of {a.name}: ", confirm=True), by=admin)
    print(f"added account {acc.name} ({acc.role}) to {ds.root}")
    return 0


def cmd_users_list(a: argparse.Namespace) -> int:
    from choreo.dataset.accounts import list_accounts
    from choreo.dataset.store import Dataset

    rows = [{"name": x.name, "role": x.role, "state": x.state()} for x in list_accounts(Dataset.open(a.ds))]
    if a.format == "json":
        print(json.dumps(rows, indent=2, ensure_ascii=False))
        return 0
    if not rows:
        print(
            "no accounts: anyone writes under the name they type (add the first admin: choreo users add DS NAME "
            "--role admin)"
        )
        return 0
    w = max(4, *(len(r["name"]) for r in rows))
    print(f"{'name':<{w}}  {'role':<9}  state")
    for r in rows:
        print(f"{r['name']:<{w}}  {r['role']:<9}  {r['state']}")
    return 0


def _cmd_set_disabled(a: argparse.Namespace, disabled: bool) -> int:
    from choreo.dataset.accounts import set_disabled
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    verb = "disable" if disabled else "enable"
    with acting_as(ds, a.as_account, f"{verb} an account") as admin:
        acc = set_disabled(ds, a.name, disabled, by=admin)
    print(f"account {acc.name} ({acc.role}) is {acc.state()}")
    return 0


def cmd_users_passwd(a: argparse.Namespace) -> int:
    from choreo.dataset.accounts import change_password, get_account
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    if get_account(ds, a.name) is None:
        raise DatasetError(f"{ds.root}: no account {a.name!r}; 'choreo users list {a.ds}' shows them")
    with acting_as(ds, a.as_account or a.name, "change a password") as by:
        acc = change_password(ds, a.name, read_password(f"new password of {a.name}: ", confirm=True), by=by)
    print(f"changed the password of {acc.name}; its other sessions are signed out")
    return 0


# -- the review workflow ---------------------------------------------------------------


def cmd_submit(a: argparse.Namespace) -> int:
    from choreo.dataset.annotation import submit
    from choreo.dataset.choreography import current_revision, find_dance
    from choreo.dataset.editing import specs_from_steps
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    cid = find_dance(ds.read("choreographies"), a.dance, ds.root)
    with acting_as(ds, a.as_account, "submit a dance") as session:
        who = _who(session, a.as_account, "submit")
        row, steps = current_revision(ds, cid)
        rev = submit(ds, cid, int(row["revision"]), specs_from_steps(steps), who, a.comment, actor=session)
    print(f"{cid}: revision {rev} submitted for review by {who}")
    return 0


def cmd_review(a: argparse.Namespace) -> int:
    from choreo.dataset.annotation import review
    from choreo.dataset.choreography import current_revision, find_dance
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    cid = find_dance(ds.read("choreographies"), a.dance, ds.root)
    with acting_as(ds, a.as_account, "review a dance") as session:
        who = _who(session, a.as_account, "review")
        row, _ = current_revision(ds, cid)
        rev = review(ds, cid, int(row["revision"]), who, a.approve, a.comment, actor=session)
    print(f"{cid}: revision {rev} {'approved' if a.approve else 'sent back to draft'} by {who}")
    return 0


def cmd_history(a: argparse.Namespace) -> int:
    from choreo.dataset.choreography import find_dance, history_of
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    ch = ds.read("choreographies")
    h = history_of(ch, find_dance(ch, a.dance, ds.root))
    rows = [
        {
            "revision": int(r.revision),
            "status": str(r.status),
            "who": str(r.annotator),
            "when": r.created_at.strftime("%Y-%m-%dT%H:%M:%S.%fZ"),
            "session": None if r.session_id is None else str(r.session_id),
            "comment": None if r.comment is None else str(r.comment),
        }
        for r in h.astype(object).where(h.notna(), None).itertuples()
    ]
    if a.format == "json":
        print(json.dumps(rows, indent=2, ensure_ascii=False))
        return 0
    first = h.iloc[0]
    print(f"{first['choreography_id']} ({first['name']}, track {first['track_id']}), created by {first['annotator']}")
    w = max(3, *(len(r["who"]) for r in rows))
    print(f"{'rev':>3}  {'status':<9}  {'who':<{w}}  {'when':<20}  {'session':<18}  comment")
    for r in rows:
        print(
            f"{r['revision']:>3}  {r['status']:<9}  {r['who']:<{w}}  {r['when'][:19] + 'Z':<20}  "
            f"{r['session'] or '-':<18}  {r['comment'] or ''}"
        )
    return 0


def register(sub) -> None:
    s = sub.add_parser("users", help="accounts of a dataset: add, list, disable, enable, change a password")
    us = s.add_subparsers(dest="users_command", required=True)
    as_help = "the admin doing it (their password is asked, or the first line of stdin)"

    u = us.add_parser("add", help="add an account (the first one is an admin, added without --as)")
    u.add_argument("ds", help="the dataset directory")
    u.add_argument("name", help="the new account's name")
    u.add_argument("--role", required=True, choices=("annotator", "reviewer", "admin"))
    u.add_argument("--as", dest="as_account", metavar="ADMIN", help=as_help + "; then the new password")
    u.set_defaults(func=cmd_users_add)

    u = us.add_parser("list", help="every account: name, role, state (active, disabled, locked)")
    u.add_argument("ds", help="the dataset directory")
    u.add_argument("--format", choices=("text", "json"), default="text")
    u.set_defaults(func=cmd_users_list)

    for verb, disabled in (("disable", True), ("enable", False)):
        u = us.add_parser(
            verb,
            help="disable an account (its sessions end)"
            if disabled
            else "enable an account again (its sign-in lock cleared)",
        )
        u.add_argument("ds", help="the dataset directory")
        u.add_argument("name", help="the account")
        u.add_argument("--as", dest="as_account", metavar="ADMIN", help=as_help)
        u.set_defaults(func=lambda a, d=disabled: _cmd_set_disabled(a, d))

    u = us.add_parser("passwd", help="change an account's password (the account itself, or an admin with --as)")
    u.add_argument("ds", help="the dataset directory")
    u.add_argument("name", help="the account whose password changes")
    u.add_argument(
        "--as",
        dest="as_account",
        metavar="ACCOUNT",
        help="who changes it (default: the account itself, with its current password); then the new password",
    )
    u.set_defaults(func=cmd_users_passwd)

    as_person = (
        "the account doing it (password asked, or the first line of stdin); in a dataset without accounts, the name"
    )
    s = sub.add_parser("submit", help="submit a dance's current revision for review")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("dance", help="choreography_id or name")
    s.add_argument("--as", dest="as_account", metavar="ACCOUNT", help=as_person)
    s.add_argument("--comment", help="what the reviewer should know")
    s.set_defaults(func=cmd_submit)

    s = sub.add_parser("review", help="approve a submitted dance, or send it back with a comment")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("dance", help="choreography_id or name")
    g = s.add_mutually_exclusive_group(required=True)
    g.add_argument("--approve", dest="approve", action="store_true")
    g.add_argument("--send-back", dest="approve", action="store_false")
    s.add_argument("--as", dest="as_account", metavar="ACCOUNT", help=as_person)
    s.add_argument("--comment", help="what to change (required to send back)")
    s.set_defaults(func=cmd_review)

    s = sub.add_parser("history", help="a dance's revisions: status, who, when, session, comment")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("dance", help="choreography_id or name")
    s.add_argument("--format", choices=("text", "json"), default="text")
    s.set_defaults(func=cmd_history)
