"""The baseline page of ``bench_annotator.py``'s first-load figure: one heading and one small plotly chart."""

import plotly.graph_objects as go
import streamlit as st

st.title("Floor")
st.plotly_chart(go.Figure(go.Scatter(x=[0, 1, 2], y=[1, 3, 2])))
