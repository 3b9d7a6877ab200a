"""Validate: the validator's findings, each linked to the track, dance or clip it concerns."""

import pandas as pd
import streamlit as st

from choreo.annotator import state, widgets
from choreo.annotator.text import plain
from choreo.dataset.choreography import latest
from choreo.dataset.validate import summary_line

st.title("Validate")
rep = state.report()
st.caption(plain(summary_line(rep)) + " - audio is not decoded here; run 'choreo validate' for the full file checks")
c1, c2, c3 = st.columns(3)
c1.metric("Errors", rep.count("error"))
c2.metric("Warnings", rep.count("warning"))
c3.metric("Infos", rep.count("info"))
if not rep.findings:
    st.success("No findings.")
    st.stop()
t = state.tables()
ch = latest(t["choreographies"])
dance_track = dict(zip(ch["name"].astype(str), ch["track_id"].astype(str)))
tracks = set(t["tracks"]["track_id"].astype(str))
clips = set(t["clips"]["clip_id"].astype(str))
c3d = set(t["c3d_files"]["c3d_id"].astype(str))


def link(table: str, key: str) -> str | None:
    """Where a finding is fixed: the dance on Annotate, the track, or the clip or file on Library."""
    head = key.split(" ")[0]
    if head in dance_track:
        return f"annotate?track={dance_track[head]}&dance={head}"
    if head in tracks:
        return f"annotate?track={head}"
    if head in clips:
        return f"library?clip={head}"
    if head in c3d:
        return f"library?c3d={head}"
    return None


df = pd.DataFrame([f.as_dict() for f in rep.findings])
df["open"] = [link(tb, k) for tb, k in zip(df["table"], df["key"])]
c1, c2 = st.columns([1, 2])
sev = c1.multiselect("Severity", ["error", "warning", "info"], default=["error", "warning"], key="val_sev")
codes = c2.multiselect("Codes", sorted(df["code"].unique()), key="val_codes")
shown = df[df["severity"].isin(sev) & (df["code"].isin(codes) if codes else True)]
n = widgets.FINDINGS_N.get()
ev = st.dataframe(
    shown[["severity", "code", "table", "key", "message", "fix", "open"]],
    hide_index=True,
    width="stretch",
    key=f"findings_{n}",
    on_select="rerun",
    selection_mode="single-row",
    column_config={"open": st.column_config.TextColumn("opens", help="where choosing the row takes you")},
)
st.caption("Choose a finding's row to open the dance, track, clip or file it concerns.")
if ev.selection.rows and isinstance(shown.iloc[ev.selection.rows[0]]["open"], str):
    state.open_link(shown.iloc[ev.selection.rows[0]]["open"], widgets.FINDINGS_N)
