"""The annotator app: ``choreo annotate [DS]`` runs it; pages only render and call the dataset layer."""

import streamlit as st

from choreo.annotator import session, state, widgets
from choreo.annotator.views import signin

st.set_page_config(page_title="choreo annotator", layout="wide")
PAGES = [
    st.Page("screens/tracks.py", title="Tracks", url_path="tracks"),
    st.Page("screens/annotate.py", title="Annotate", url_path="annotate"),
    st.Page("screens/library.py", title="Library", url_path="library"),
    st.Page("screens/agreement.py", title="Agreement", url_path="agreement"),
    st.Page("screens/validate.py", title="Validate", url_path="validate"),
    st.Page("screens/export.py", title="Export", url_path="export"),
]


def _start() -> None:
    # Streamlit serves its default page at "/" only, so "/tracks" would be "page not found" if Tracks were the
    # default: the default is this redirect instead, and every page keeps its own address.
    st.switch_page(PAGES[0], query_params=dict(st.query_params))


page = st.navigation([st.Page(_start, title="Start", url_path="start", default=True)] + PAGES, position="hidden")
ds = state.dataset()
if state.has_accounts() and signin.live_session(ds) is None:
    # A dataset with accounts: no page before a sign-in (each write is the account's). The address stays that of
    # the page asked for, which the run after the sign-in shows.
    signin.sign_in_page(ds)
    st.stop()
for p in PAGES:  # the page list, with the person's name and autosave choice carried in every link
    st.sidebar.page_link(p, query_params=state.person_params())
st.sidebar.divider()
state.person_box()  # drawn here, outside the pages, so the name and the autosave choice stay across page changes
if (
    session.bursts() and page.url_path != "annotate"
):  # leaving Annotate ends the tab's bursts of autosaved edits: each becomes one revision
    session.end_bursts(ds, idle_only=False)
state.unload_guard(session.unsaved())
widgets.page_run_starts()
page.run()
