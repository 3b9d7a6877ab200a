"""The Annotate page's Agreement view: how far the dances of this track by different annotators agree."""

from __future__ import annotations

import pandas as pd
import streamlit as st

from choreo.annotator.text import plain
from choreo.dataset.agreement import agreement


def agreement_view(t, track_id: str) -> None:
    rep = agreement(t, [track_id])
    if not rep.pairs:
        st.info("Only one annotator has choreographed this track; agreement needs dances by two.")
    else:
        st.metric("BLEU (this track)", f"{rep.corpus_bleu:.1f}")
        st.metric("Beats with the same CAU", f"{rep.beat_share:.0%}")
        st.dataframe(
            pd.DataFrame([p.__dict__ for p in rep.pairs]), hide_index=True, width="stretch", key="agreement_pairs"
        )
    st.caption(plain(rep.signature))
