"""Signing in, for a dataset with accounts (:mod:`choreo.dataset.accounts`): the sign-in page shown instead of every
page while the tab has no live session, and the sidebar's account box with Sign out.

The tab keeps its :class:`~choreo.dataset.accounts.SessionToken` in :data:`choreo.annotator.widgets.SIGNED_IN` and
the app checks it again (``session_of``) at every run, so a session that expired, was signed out elsewhere, or whose
account was disabled lands back here. Every write passes the session as ``actor=``: the dataset layer, not this page,
decides what the account may do.
"""

from __future__ import annotations

from datetime import datetime

import streamlit as st

from choreo.annotator import session, widgets
from choreo.annotator.text import plain
from choreo.dataset import accounts, annotation
from choreo.dataset.accounts import SessionToken, SignInRefused
from choreo.dataset.store import Dataset

WORDS = {
    "credentials": "Wrong account name or password.",
    "disabled": "This account is disabled; an admin can enable it (`choreo users enable`).",
}
"""What a refused sign-in says, by :attr:`SignInRefused.reason` (an unknown name and a wrong password alike)."""


def refusal_words(exc: SignInRefused) -> str:
    """The refusal in plain words; a lock says until when, in the server's local time (HH:MM)."""
    if exc.reason == "locked" and exc.locked_until_s is not None:
        until = datetime.fromtimestamp(exc.locked_until_s).strftime("%H:%M")
        return f"This account is locked after too many wrong passwords, until {until}. Try again then, or ask an admin."
    return WORDS.get(exc.reason, WORDS["credentials"])


def live_session(ds: Dataset) -> SessionToken | None:
    """The tab's session as it is now (role, state), or None: it ended (expired, signed out, account disabled) or the
    tab never signed in. An ended one is forgotten, with a note for the sign-in page."""
    s = widgets.SIGNED_IN.get()
    live = None if s is None else accounts.session_of(ds, s.token)
    if live is None:
        if s is not None:
            widgets.SIGNED_IN.pop()
            widgets.SIGN_IN_NOTE.set(
                f"The session of {s.account.name} has ended (it expired, was signed out, or the account was "
                "disabled): sign in again. Autosaved edits are kept in your working copies."
            )
        return None
    widgets.SIGNED_IN.set(live)
    return live


def sign_in_page(ds: Dataset) -> None:
    """The sign-in form: account name and password, then the page the address asked for."""
    st.title("Sign in")
    st.caption(
        f"Dataset {plain(ds.root)} has accounts: every save, submission and review is recorded under the account "
        "signed in. An admin adds accounts with `choreo users add`."
    )
    note = widgets.SIGN_IN_NOTE.get()
    if note:
        st.info(plain(note))
    with st.form("sign_in", clear_on_submit=True):
        name = st.text_input("Account name", key=widgets.SIGN_IN_NAME.name, autocomplete="username")
        password = st.text_input(
            "Password", type="password", key=widgets.SIGN_IN_PASSWORD.name, autocomplete="current-password"
        )
        go = st.form_submit_button("Sign in", type="primary")
    if not go:
        return
    try:
        s = accounts.sign_in(ds, name, password, client="app")
    except SignInRefused as exc:
        st.error(refusal_words(exc))
        return
    if not annotation.same_person(widgets.EDITS_OF.get(), s.account.name):
        widgets.EDIT.drop()  # the tab's unsaved edits were another person's: theirs stay in their working copies
    widgets.EDITS_OF.set(s.account.name)
    widgets.SIGNED_IN.set(s)
    widgets.SIGN_IN_NOTE.pop()
    st.rerun()


def sign_out(ds: Dataset) -> None:
    """Sign Out's callback: the tab's bursts of autosaved edits become revisions first (under this session)."""
    session.end_bursts(ds, idle_only=False)
    s = widgets.SIGNED_IN.pop()
    if s is not None:
        accounts.sign_out(ds, s)
    widgets.SIGN_IN_NOTE.set("Signed out.")


def account_box(ds: Dataset, s: SessionToken) -> None:
    """The sidebar's account: who is signed in, the role, and Sign out."""
    until = datetime.fromtimestamp(s.expires_at_s).strftime("%H:%M")
    st.sidebar.markdown(f"Signed in as **{plain(s.account.name)}** ({plain(s.account.role)})")
    st.sidebar.caption(f"Every revision you write records this account; the session lasts until {until}.")
    st.sidebar.button("Sign out", key="sign_out", on_click=sign_out, args=(ds,))
