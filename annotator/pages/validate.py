import pandas as pd
import streamlit as st

from annotator import state
from dataset.validate import summary_line

st.title("Validate")
rep = state.report()
st.caption(summary_line(rep) + " - audio is not decoded here; run 'choreo validate' for the full file checks")
c1, c2, c3 = st.columns(3)
c1.metric("Errors", rep.count("error"))
c2.metric("Warnings", rep.count("warning"))
c3.metric("Infos", rep.count("info"))
if rep.findings:
    df = pd.DataFrame([f.as_dict() for f in rep.findings])
    sev = st.multiselect("Severity", ["error", "warning", "info"], default=["error", "warning"])
    st.dataframe(df[df["severity"].isin(sev)], hide_index=True, use_container_width=True)
else:
    st.success("No findings.")
