"""Accounts, roles and sign-in sessions of a dataset: who may write which revision.

A dataset without accounts (no ``accounts.json``) works as it always has: whoever
types a name writes under it. Once it has an account, every choreography write names
its *actor*, and :func:`authorize` decides:

* a :class:`SessionToken` from :func:`sign_in` (or :func:`session_of`): a signed-in
  account, allowed what :data:`PERMISSIONS` gives its role;
* an origin string, ``import:<tool>`` or ``model:<run>``: a writer that is no person
  (an importer, ``choreo predict --into``), allowed drafts only (:data:`ORIGIN_ACTIONS`);
* nothing: refused with :class:`PermissionDenied` (exit 2 at the command line).

Roles, each including the one before: ``annotator`` (create, edit, restore and submit
dances, a colleague's too), ``reviewer`` (also approve or send back a submission, never
one of a dance they authored or edited: see
:func:`choreo.dataset.choreography.content_authors`), ``admin`` (also manage accounts,
tracks and the CAU library).

The file, ``DS/accounts.json`` (mode 0600, outside the manifest: no card lists it and no
export copies it), holds each account's name, role, state and argon2id password hash
(``argon2-cffi``), the failed sign-in count and lock, and the open sessions by the
SHA-256 of their token (a token is 256 random bits, so a fast hash cannot be searched;
the token itself is never stored). It is changed read-modify-write under the dataset's
writers' lock and replaced atomically. Times in it are seconds since the epoch [s].

Sign-in: a wrong password counts against the account; :data:`MAX_FAILED_ATTEMPTS` in a
row lock it for :data:`LOCK_S` (counts and lock are persisted, so a restart does not
reset them); a correct password resets the count. A session lasts
:data:`SESSION_TTL_S` unless signed out; disabling an account or changing its password
ends its sessions.

The threat model this answers: people using the app (or a colleague's CLI) may not write
or approve as someone else, nor approve their own work. Whoever can write the dataset's
files can still change anything (the file itself included): accounts do not replace file
permissions on the folder.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import re
import secrets
import time
import unicodedata
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from typing import Any, Iterator

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError, VerifyMismatchError

from choreo.dataset.store import Dataset, DatasetError, printable

FORMAT_VERSION = 1
ROLES = ("annotator", "reviewer", "admin")
SESSION_TTL_S = 12 * 3600.0  # a sign-in lasts a working day
MAX_FAILED_ATTEMPTS = 5  # wrong passwords in a row that lock an account ...
LOCK_S = 15 * 60.0  # ... for this long [s]
MIN_PASSWORD_CHARS, MAX_PASSWORD_CHARS = 8, 1024
MAX_NAME_CHARS = 64
ORIGIN_PREFIXES = ("import:", "model:")  # writers that are no person; no account may be named so

ACTIONS: dict[str, str] = {
    "create": "create a dance",
    "edit": "save a draft of a dance",
    "restore": "restore a revision",
    "submit": "submit a dance for review",
    "review": "review (approve or send back) a dance",
    "manage_accounts": "manage accounts",
    "manage_tracks": "add or change tracks",
    "manage_library": "change the CAU library",
}
"""Every action the roles govern, with the words a refusal uses."""

_ANNOTATE = frozenset({"create", "edit", "restore", "submit"})
PERMISSIONS: dict[str, frozenset[str]] = {
    "annotator": _ANNOTATE,
    "reviewer": _ANNOTATE | {"review"},
    "admin": _ANNOTATE | {"review", "manage_accounts", "manage_tracks", "manage_library"},
}
"""Role -> the actions it may do (the role matrix)."""

ORIGIN_ACTIONS = frozenset({"create", "edit"})
"""What an ``import:``/``model:`` origin may do: write drafts, never submit, review or restore."""

HASHER = PasswordHasher()  # argon2id, RFC 9106's low-memory profile (64 MiB, 3 passes); tests use a cheaper one


def _now_s() -> float:
    return time.time()


def _iso(t_s: float) -> str:
    return datetime.fromtimestamp(t_s, timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


class PermissionDenied(DatasetError):
    """The actor may not do this (exit code 2). The message names the account, its role and the action."""


class SignInRefused(PermissionDenied):
    """A sign-in that did not open a session.

    ``reason`` is ``credentials`` (no such account or a wrong password: the message does not say which),
    ``locked`` (too many wrong passwords; ``locked_until_s`` says until when [s since the epoch]) or ``disabled``.
    ``attempts_left`` is how many more wrong passwords lock the account (None when not told).
    """

    def __init__(
        self, message: str, reason: str, locked_until_s: float | None = None, attempts_left: int | None = None
    ):
        super().__init__(message)
        self.reason = reason
        self.locked_until_s = locked_until_s
        self.attempts_left = attempts_left


@dataclass(frozen=True, kw_only=True)
class Account:
    """An account as callers see it (the password hash stays in the file)."""

    name: str
    role: str  # one of ROLES
    disabled: bool = False
    created_at: str = ""  # ISO 8601 UTC
    failed_attempts: int = 0  # wrong passwords since the last sign-in or lock
    locked_until_s: float | None = None  # [s since the epoch]; None when not locked

    def locked(self, now_s: float | None = None) -> bool:
        return self.locked_until_s is not None and (_now_s() if now_s is None else now_s) < self.locked_until_s

    def state(self, now_s: float | None = None) -> str:
        """``active``, ``disabled`` or ``locked`` (too many wrong passwords, for a while)."""
        return "disabled" if self.disabled else "locked" if self.locked(now_s) else "active"

    def may(self, action: str) -> bool:
        return action in PERMISSIONS[self.role]


@dataclass(frozen=True, kw_only=True)
class SessionToken:
    """A signed-in session: pass it as ``actor`` to the dataset's writers.

    ``token`` is the secret a client keeps (the app, in its session state or a cookie) and gives
    back to :func:`session_of`; ``session_id`` is public and recorded in every revision written
    in the session. Only a hash of the token is stored.
    """

    session_id: str
    account: Account
    created_at_s: float  # [s since the epoch]
    expires_at_s: float  # [s since the epoch]
    token: str = field(repr=False, compare=False)


@dataclass(frozen=True)
class Writer:
    """Who a permitted write is recorded as: the revision's ``annotator`` and ``session_id``."""

    name: str
    session_id: str | None  # the session, the import:/model: origin, or None (a dataset without accounts)
    account: Account | None = None  # the signed-in account, when there is one


# -- the file ----------------------------------------------------------------------


def _token_hash(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def _person_key(name: str) -> str:
    from choreo.dataset.annotation import person_key  # the one definition of "the same person"

    return person_key(name)


def _load(ds: Dataset) -> dict[str, Any]:
    raw = ds.read_accounts_file()
    if raw is None:
        return {"format_version": FORMAT_VERSION, "accounts": [], "sessions": []}
    try:
        state = json.loads(raw.decode("utf-8"))
        if not isinstance(state, dict) or state.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"format_version {state.get('format_version') if isinstance(state, dict) else None!r}")
        for a in state["accounts"]:
            if a["role"] not in ROLES or not isinstance(a["name"], str) or not isinstance(a["password_hash"], str):
                raise ValueError(f"account {a.get('name')!r} is malformed")
        for s in state["sessions"]:
            str(s["session_id"]), str(s["token_sha256"]), str(s["account"]), float(s["expires_at_s"])
    except (ValueError, KeyError, TypeError, UnicodeDecodeError, RecursionError) as exc:
        raise DatasetError(
            f"{ds.accounts_path}: not a readable accounts file ({printable(str(exc)[:200])}); restore it from a backup"
        ) from None
    return state


def _save(ds: Dataset, state: dict[str, Any], now_s: float) -> None:
    state["sessions"] = [s for s in state["sessions"] if float(s["expires_at_s"]) > now_s]  # expired ones go
    ds.write_accounts_file((json.dumps(state, indent=1, ensure_ascii=False) + "\n").encode("utf-8"))


@contextlib.contextmanager
def _editing(ds: Dataset) -> Iterator[dict[str, Any]]:
    """The accounts state, read under the writers' lock and written back when the block ends without error."""
    with ds.lock():
        state = _load(ds)
        yield state
        _save(ds, state, _now_s())


def _entry(state: dict[str, Any], name: str) -> dict[str, Any] | None:
    key = _person_key(name)
    return next((a for a in state["accounts"] if _person_key(a["name"]) == key), None)


def _account(a: dict[str, Any]) -> Account:
    return Account(
        name=a["name"],
        role=a["role"],
        disabled=bool(a.get("disabled", False)),
        created_at=str(a.get("created_at", "")),
        failed_attempts=int(a.get("failed_attempts", 0)),
        locked_until_s=None if a.get("locked_until_s") is None else float(a["locked_until_s"]),
    )


# -- reading -----------------------------------------------------------------------


def has_accounts(ds: Dataset) -> bool:
    """Whether the dataset has any account (then every choreography write needs a permitted actor)."""
    return bool(_load(ds)["accounts"])


def list_accounts(ds: Dataset) -> list[Account]:
    """Every account, in the order they were added."""
    return [_account(a) for a in _load(ds)["accounts"]]


def get_account(ds: Dataset, name: str) -> Account | None:
    """The account of ``name`` (case and runs of spaces do not matter), or None."""
    a = _entry(_load(ds), name)
    return None if a is None else _account(a)


def session_of(ds: Dataset, token: str) -> SessionToken | None:
    """The live session of ``token``: None when unknown, signed out, expired, or its account is disabled."""
    if not isinstance(token, str) or not token:
        return None
    state, now = _load(ds), _now_s()
    digest = _token_hash(token)
    for s in state["sessions"]:
        if hmac.compare_digest(str(s["token_sha256"]), digest):
            if float(s["expires_at_s"]) <= now:
                return None
            a = _entry(state, s["account"])
            if a is None or a.get("disabled"):
                return None
            return SessionToken(
                session_id=str(s["session_id"]),
                account=_account(a),
                created_at_s=float(s.get("created_at_s", 0.0)),
                expires_at_s=float(s["expires_at_s"]),
                token=token,
            )
    return None


def account_of(ds: Dataset, token: str) -> Account | None:
    """The account signed in with ``token``, as it is now (role, state), or None (see :func:`session_of`)."""
    s = session_of(ds, token)
    return None if s is None else s.account


# -- checks ------------------------------------------------------------------------


def check_name(name: str) -> str:
    """``name`` stripped, if it can name an account: 1 to MAX_NAME_CHARS printable characters with a letter or
    digit, not an origin (``import:``/``model:``); else DatasetError saying why."""
    if not isinstance(name, str):
        raise DatasetError("an account name is text")
    n = name.strip()
    shown = printable(repr(name))
    if not n:
        raise DatasetError("an account needs a name")
    if len(n) > MAX_NAME_CHARS:
        raise DatasetError(f"account name {shown[:80]}... is {len(n)} characters; at most {MAX_NAME_CHARS}")
    if any(unicodedata.category(c) in ("Cc", "Cf", "Zl", "Zp") for c in n):
        raise DatasetError(f"account name {shown} holds control characters; use letters, digits, spaces, '.', '-'")
    if not any(c.isalnum() for c in n):
        raise DatasetError(f"account name {shown} has no letter or digit")
    if n.casefold().startswith(ORIGIN_PREFIXES):
        raise DatasetError(
            f"account name {shown}: names beginning {' or '.join(ORIGIN_PREFIXES)} are kept for imports and models"
        )
    return n


def check_password(password: str) -> str:
    if not isinstance(password, str) or not MIN_PASSWORD_CHARS <= len(password) <= MAX_PASSWORD_CHARS:
        raise DatasetError(f"a password has {MIN_PASSWORD_CHARS} to {MAX_PASSWORD_CHARS} characters")
    if not password.strip():
        raise DatasetError("a password of spaces only is not a password")
    if any(unicodedata.category(c) == "Cc" for c in password):
        raise DatasetError("a password holds no control characters (a line break or tab among them)")
    return password


def check_role(role: str) -> str:
    if role not in ROLES:
        raise DatasetError(f"unknown role {printable(repr(role))}; use one of {', '.join(ROLES)}")
    return role


def is_origin(actor: object) -> bool:
    """Whether ``actor`` names a writer that is no person: ``import:<tool>`` or ``model:<run>``."""
    return (
        isinstance(actor, str)
        and actor.startswith(ORIGIN_PREFIXES)
        and re.fullmatch(r"(import|model):[^\s\x00-\x1f\x7f]{1,72}", actor) is not None
    )


def _roles_that(action: str) -> str:
    return " or ".join(r for r in ROLES if action in PERMISSIONS[r])


def _article(role: str) -> str:
    return "an" if role[0] in "aeiou" else "a"


def authorize(ds: Dataset, actor: object, action: str, annotator: str | None = None) -> Writer:
    """Who writes, if ``actor`` may do ``action`` on ``ds``; else :class:`PermissionDenied` saying why.

    ``actor``: a :class:`SessionToken`, an origin (``import:...``/``model:...``) or None. ``annotator`` is the name
    the caller would record: in a dataset without accounts it is the writer (as before accounts); with a session it
    must be the account's own name, or empty; with an origin it names whom the source credits (a Label Studio user),
    the origin itself when empty.
    """
    from choreo.dataset.annotation import check_annotator, same_person

    if action not in ACTIONS:
        raise ValueError(f"unknown action {action!r}")
    what = ACTIONS[action]
    if is_origin(actor):
        if action not in ORIGIN_ACTIONS:
            raise PermissionDenied(f"{actor} cannot {what}: imports and models write drafts only; a person does that")
        return Writer(check_annotator(annotator or str(actor)), str(actor))
    if isinstance(actor, SessionToken):
        live = session_of(ds, actor.token)
        if live is None or live.session_id != actor.session_id:
            raise PermissionDenied(
                f"the session of {actor.account.name} has ended (signed out, expired, or the account was disabled); "
                f"sign in again to {what}"
            )
        acc = live.account
        if not acc.may(action):
            raise PermissionDenied(
                f"{acc.name} is {_article(acc.role)} {acc.role} and may not {what}: that needs the role "
                f"{_roles_that(action)}"
            )
        if annotator and annotator.strip() and not same_person(annotator, acc.name):
            raise PermissionDenied(
                f"{acc.name} is signed in; a revision cannot be written under another name "
                f"({printable(repr(annotator))})"
            )
        return Writer(acc.name, live.session_id, acc)
    if actor is not None:
        raise DatasetError(
            f"actor {printable(repr(actor))[:80]} is neither a signed-in session nor an origin (import:..., model:...)"
        )
    if has_accounts(ds):
        raise PermissionDenied(
            f"{ds.root} has accounts: only a signed-in account of the role {_roles_that(action)} may {what} (sign "
            "in in the app, or give --as ACCOUNT at the command line)"
        )
    return Writer(check_annotator(annotator or ""), None)


def require(ds: Dataset, actor: object, action: str) -> None:
    """Refuse ``actor`` (:class:`PermissionDenied`) unless it may ``action``: the check of the writers that record no
    revision (tracks, beat grids, features, the CAU library), which take ``actor`` keyword-only.

    ``actor`` None is not checked there: the command line and scripts, run by whoever owns the dataset's folder
    (who can change any file anyway: see the threat model). The app always passes its signed-in session.
    """
    if actor is not None:
        authorize(ds, actor, action)


# -- sign-in -----------------------------------------------------------------------


def _verify(hash_: str, password: str) -> bool:
    try:
        return HASHER.verify(hash_, password)
    except VerifyMismatchError:
        return False
    except (VerificationError, InvalidHashError):
        return False


def _refused_credentials(left: int | None = None) -> SignInRefused:
    return SignInRefused("wrong account name or password", "credentials", attempts_left=left)


def _refused_locked(name: str, until_s: float) -> SignInRefused:
    return SignInRefused(
        f"account {name} is locked after {MAX_FAILED_ATTEMPTS} wrong passwords, until {_iso(until_s)}; try again "
        "then, or ask an admin to enable it",
        "locked",
        locked_until_s=until_s,
    )


def verify_password(ds: Dataset, name: str, password: str) -> Account:
    """The account, if ``password`` is its password; else :class:`SignInRefused` (and a wrong one is counted).

    An unknown name and a wrong password are refused alike (the message does not tell which), after the same work.
    A locked account is refused without looking at the password; a disabled one after it.
    """
    state = _load(ds)
    a = _entry(state, name) if isinstance(name, str) and name.strip() else None
    now = _now_s()
    if a is None:
        HASHER.hash(password if isinstance(password, str) and password else "-")  # the time a verify takes
        raise _refused_credentials()
    acc = _account(a)
    if acc.locked(now):
        raise _refused_locked(acc.name, float(acc.locked_until_s or now))
    ok = isinstance(password, str) and _verify(a["password_hash"], password)
    with _editing(ds) as st:  # count, or reset the count, on the state as it is under the lock
        e = _entry(st, acc.name)
        if e is None:
            raise _refused_credentials()
        cur = _account(e)
        if cur.locked(now):  # locked by a parallel attempt meanwhile
            raise _refused_locked(cur.name, float(cur.locked_until_s or now))
        failure: SignInRefused | None = None
        if not ok:
            e["failed_attempts"] = cur.failed_attempts + 1
            if e["failed_attempts"] >= MAX_FAILED_ATTEMPTS:
                e["failed_attempts"], e["locked_until_s"] = 0, now + LOCK_S
                failure = _refused_locked(cur.name, now + LOCK_S)
            else:
                failure = _refused_credentials(MAX_FAILED_ATTEMPTS - e["failed_attempts"])
        else:
            e["failed_attempts"], e["locked_until_s"] = 0, None
            if HASHER.check_needs_rehash(e["password_hash"]):  # stronger settings since: rehash now, with the password
                e["password_hash"] = HASHER.hash(password)
    if failure is not None:  # raised after the block, so the count is written
        raise failure
    if cur.disabled:
        raise SignInRefused(f"account {cur.name} is disabled; an admin can enable it", "disabled")
    return replace(cur, failed_attempts=0, locked_until_s=None)


def sign_in(ds: Dataset, name: str, password: str, ttl_s: float = SESSION_TTL_S, client: str = "app") -> SessionToken:
    """Check the password (:func:`verify_password`) and open a session of ``ttl_s`` seconds.

    ``client`` (``app``, ``cli``) begins the session id, so a revision's history tells where it was written.
    """
    if not re.fullmatch(r"[a-z]{1,12}", client):
        raise ValueError(f"client {client!r}: a short lower-case word")
    if not ttl_s > 0:
        raise DatasetError(f"a session lasts a positive number of seconds, not {ttl_s!r}")
    acc = verify_password(ds, name, password)
    token = secrets.token_urlsafe(32)
    now = _now_s()
    sid = f"{client}-{secrets.token_hex(6)}"
    with _editing(ds) as st:
        e = _entry(st, acc.name)
        if e is None or e.get("disabled"):  # disabled or removed between the check and here
            raise SignInRefused(f"account {acc.name} is disabled; an admin can enable it", "disabled")
        st["sessions"].append(
            {
                "session_id": sid,
                "token_sha256": _token_hash(token),
                "account": e["name"],
                "created_at_s": now,
                "expires_at_s": now + ttl_s,
            }
        )
        e["last_sign_in_at"] = _iso(now)
        acc = _account(e)
    return SessionToken(session_id=sid, account=acc, created_at_s=now, expires_at_s=now + ttl_s, token=token)


def sign_out(ds: Dataset, session: SessionToken | str) -> bool:
    """End a session (given as the SessionToken or its token); returns whether one was open."""
    token = session.token if isinstance(session, SessionToken) else session
    if ds.read_accounts_file() is None:
        return False
    digest = _token_hash(token)
    with _editing(ds) as st:
        before = len(st["sessions"])
        st["sessions"] = [s for s in st["sessions"] if not hmac.compare_digest(str(s["token_sha256"]), digest)]
        return len(st["sessions"]) < before


# -- managing accounts ---------------------------------------------------------------


def add_account(ds: Dataset, name: str, role: str, password: str, *, by: SessionToken | None = None) -> Account:
    """Add an account. The first account of a dataset must be an admin and needs no ``by``; every later one is
    added ``by`` an admin's session. A name already taken (ignoring case and spacing) is refused."""
    name, role, password = check_name(name), check_role(role), check_password(password)
    if has_accounts(ds):
        authorize(ds, by, "manage_accounts")
    elif role != "admin":
        raise DatasetError(
            f"{ds.root} has no accounts yet: the first is an admin (--role admin), who then adds the others"
        )
    hash_ = HASHER.hash(password)
    with _editing(ds) as st:
        if st["accounts"] and by is None:  # someone added the first account meanwhile
            raise PermissionDenied(f"{ds.root} has accounts now: adding one needs an admin (--as ADMIN)")
        taken = _entry(st, name)
        if taken is not None:
            raise DatasetError(f"{ds.root}: account {taken['name']} exists already")
        entry = {
            "name": name,
            "role": role,
            "disabled": False,
            "password_hash": hash_,
            "created_at": _iso(_now_s()),
            "created_by": by.account.name if by is not None else None,
            "failed_attempts": 0,
            "locked_until_s": None,
        }
        st["accounts"].append(entry)
    return _account(entry)


def _managed(st: dict[str, Any], ds: Dataset, name: str) -> dict[str, Any]:
    e = _entry(st, name)
    if e is None:
        raise DatasetError(f"{ds.root}: no account {printable(repr(name))}; 'choreo users list {ds.root}' shows them")
    return e


def set_disabled(ds: Dataset, name: str, disabled: bool, *, by: SessionToken | None) -> Account:
    """Disable (its sessions end) or enable (its lock and count cleared) an account; ``by`` an admin's session.

    The last enabled admin cannot be disabled: nobody could manage the accounts after."""
    authorize(ds, by, "manage_accounts")
    with _editing(ds) as st:
        e = _managed(st, ds, name)
        if disabled and e["role"] == "admin" and not e.get("disabled"):
            admins = [a for a in st["accounts"] if a["role"] == "admin" and not a.get("disabled")]
            if len(admins) == 1:
                raise DatasetError(f"{e['name']} is the last enabled admin; add or enable another admin first")
        e["disabled"] = bool(disabled)
        if disabled:
            st["sessions"] = [s for s in st["sessions"] if _person_key(s["account"]) != _person_key(e["name"])]
        else:
            e["failed_attempts"], e["locked_until_s"] = 0, None
    return _account(e)


def change_password(ds: Dataset, name: str, new_password: str, *, by: SessionToken | None) -> Account:
    """Set an account's password, ``by`` an admin's session or the account's own; its other sessions end."""
    new_password = check_password(new_password)
    if by is None or not (by.account.name and _person_key(by.account.name) == _person_key(name)):
        authorize(ds, by, "manage_accounts")
    else:
        if session_of(ds, by.token) is None:
            raise PermissionDenied(f"the session of {by.account.name} has ended; sign in again to change the password")
    hash_ = HASHER.hash(new_password)
    with _editing(ds) as st:
        e = _managed(st, ds, name)
        e["password_hash"], e["failed_attempts"], e["locked_until_s"] = hash_, 0, None
        keep = _token_hash(by.token) if by is not None else None
        st["sessions"] = [
            s
            for s in st["sessions"]
            if _person_key(s["account"]) != _person_key(e["name"]) or s["token_sha256"] == keep
        ]
    return _account(e)
