import streamlit as st

from annotator import state

ds = state.dataset()
m = ds.manifest()
st.title("Tracks")
st.caption(f"Dataset {ds.root} - revision {m.revision} - {m.message}")
overview = state.track_overview()
if overview.empty:
    st.info("This dataset has no tracks yet.")
else:
    c1, c2, c3 = st.columns(3)
    c1.metric("Tracks", len(overview))
    c2.metric("Dances", int(overview["dances"].sum()))
    c3.metric("Tracks with errors", int((overview["errors"] > 0).sum()))
    st.dataframe(overview, hide_index=True, use_container_width=True)
