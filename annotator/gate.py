"""The app behind an access token: ``choreo annotate --address`` other than loopback runs this.

Anyone who can reach a non-loopback address could otherwise edit the dataset. A dataset with accounts needs no
token: every page asks for a sign-in first (:mod:`choreo.annotator.views.signin`).
The token comes from the environment (:data:`TOKEN_ENV`, set by
:func:`choreo.annotator.launch.launch`); a browser session shows the app only after it
opened a URL carrying ``?token=<the token>``, then keeps access while the tab lives.
"""

import hmac
import os
import runpy

import streamlit as st

from choreo.annotator import state, widgets
from choreo.annotator.launch import APP, TOKEN_ENV

token = os.environ.get(TOKEN_ENV, "")
# A dataset with accounts asks everyone to sign in (views/signin.py) before any page: that is its guard, not a token.
if not widgets.ACCESS.get() and not state.has_accounts():
    given = st.query_params.get("token", "")
    # compare_digest: the time taken does not tell how much of a guess was right
    if not token or not hmac.compare_digest(given.encode(), token.encode()):
        st.set_page_config(page_title="choreo annotator")
        st.error(
            "This annotator needs an access token: open the address that `choreo annotate` printed "
            "(it ends in `?token=...`), or ask the person who started it."
        )
        st.stop()
    widgets.ACCESS.set(True)
runpy.run_path(str(APP), run_name="__main__")
