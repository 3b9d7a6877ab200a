"""The annotator app: ``choreo annotate [DS]`` runs it; pages only render and call the dataset layer."""

import streamlit as st

st.set_page_config(page_title="choreo annotator", layout="wide")
pages = st.navigation([
    st.Page("screens/tracks.py", title="Tracks", url_path="tracks", default=True),
    st.Page("screens/annotate.py", title="Annotate", url_path="annotate"),
    st.Page("screens/library.py", title="Library", url_path="library"),
    st.Page("screens/agreement.py", title="Agreement", url_path="agreement"),
    st.Page("screens/validate.py", title="Validate", url_path="validate"),
    st.Page("screens/export.py", title="Export", url_path="export"),
])
pages.run()
