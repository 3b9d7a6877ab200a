"""The annotator app: ``choreo annotate [DS]`` runs it; pages only render and call the dataset layer."""

import streamlit as st

st.set_page_config(page_title="choreo annotator", layout="wide")
pages = st.navigation([
    st.Page("pages/tracks.py", title="Tracks", default=True),
    st.Page("pages/dance.py", title="Dance"),
    st.Page("pages/validate.py", title="Validate"),
])
pages.run()
