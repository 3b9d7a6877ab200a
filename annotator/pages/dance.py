import pandas as pd
import streamlit as st

from annotator import state
from dataset.choreography import latest, steps_of

t = state.tables()
ch = latest(t["choreographies"])
st.title("Dance")
if ch.empty:
    st.info("This dataset has no choreographies yet.")
    st.stop()
name = st.selectbox("Dance", sorted(ch["name"].astype(str)), key="dance")
row = ch[ch["name"] == name].iloc[0]
cid, rev = str(row["choreography_id"]), int(row["revision"])
steps = steps_of(t["steps"], cid, rev)
c1, c2, c3, c4 = st.columns(4)
c1.metric("Track", str(row["track_id"]))
c2.metric("Status", str(row["status"]))
c3.metric("Steps", len(steps))
c4.metric("Beats", int(steps["n_beats"].sum()) if len(steps) else 0)
st.caption(f"Starts at {float(row['start_s']):.2f} s" + ("" if pd.isna(row["end_s"]) else f", ends at {float(row['end_s']):.2f} s") + f"; revision {rev} by {row['annotator']} at {row['created_at']}")
st.subheader("Steps")
st.dataframe(steps[["position", "cau", "start_beat", "n_beats"]], hide_index=True, use_container_width=True)
findings = [f for f in state.report().findings if f.key.split(" ")[0] == name]
if findings:
    st.subheader("Findings")
    st.dataframe(pd.DataFrame([f.as_dict() for f in findings]), hide_index=True, use_container_width=True)
st.subheader("Revision history")
hist = t["choreographies"][t["choreographies"]["choreography_id"] == cid].sort_values("revision")
st.dataframe(hist[["revision", "annotator", "status", "created_at", "comment"]], hide_index=True, use_container_width=True)
