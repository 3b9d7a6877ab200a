"""Agreement: where several annotators choreographed one track, how far their dances agree (BLEU and beats)."""

import pandas as pd
import streamlit as st

from choreo.annotator import state
from choreo.annotator.text import plain
from choreo.dataset.agreement import agreement

st.title("Agreement")
inc = st.toggle("Include model drafts (annotator 'model:...')", key="agree_models")
rep = agreement(state.tables(), include_models=inc)
if not rep.pairs:
    st.info("No track has dances by two annotators yet; agreement appears here once one has.")
    st.caption(plain(rep.signature))
    st.stop()
c1, c2, c3 = st.columns(3)
c1.metric("Tracks compared", rep.tracks_compared)
c2.metric("Corpus BLEU", f"{rep.corpus_bleu:.1f}")
c3.metric("Beats with the same CAU", f"{rep.beat_share:.1%}")
st.subheader("Per dance")
st.dataframe(
    pd.DataFrame([d.__dict__ for d in rep.dances]),
    hide_index=True,
    width="stretch",
    key="agree_dances",
    column_config={
        "bleu": st.column_config.NumberColumn("BLEU", format="%.1f"),
        "beat_share": st.column_config.NumberColumn("same CAU", format="percent"),
    },
)
st.subheader("Pairs")
st.dataframe(
    pd.DataFrame([p.__dict__ for p in rep.pairs]),
    hide_index=True,
    width="stretch",
    key="agree_pairs",
    column_config={
        "bleu": st.column_config.NumberColumn("BLEU", format="%.1f"),
        "beat_share": st.column_config.NumberColumn("same CAU", format="percent"),
    },
)
st.caption(f"{plain(rep.signature)}; also: choreo agreement DS")
