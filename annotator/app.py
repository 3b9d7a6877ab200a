"""The annotator app: ``choreo annotate [DS]`` runs it; pages only render and call the dataset layer."""

import streamlit as st

st.set_page_config(page_title="choreo annotator", layout="wide")
pages = st.navigation([
    st.Page("pages/tracks.py", title="Tracks", url_path="tracks", default=True),
    st.Page("pages/annotate.py", title="Annotate", url_path="annotate"),
    st.Page("pages/library.py", title="Library", url_path="library"),
    st.Page("pages/agreement.py", title="Agreement", url_path="agreement"),
    st.Page("pages/validate.py", title="Validate", url_path="validate"),
    st.Page("pages/export.py", title="Export", url_path="export"),
])
pages.run()
