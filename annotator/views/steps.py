"""The Edit view's steps: the warnings summed up in one line with the list behind it, and the table of steps."""

from __future__ import annotations

import html

import numpy as np
import pandas as pd
import streamlit as st

from choreo.annotator.text import plain
from choreo.dataset import editing


def steps_frame(specs, beat_times, warnings) -> pd.DataFrame:
    """One row per step: its CAU, first beat, beats, start [s] (None without a grid) and warning codes."""
    starts = editing.step_start_beats([s.n_beats for s in specs]) if specs else np.zeros(0, int)
    by_pos: dict[int, list[str]] = {}
    for w in warnings:
        if w.position is not None:
            by_pos.setdefault(w.position, []).append(w.code)
    return pd.DataFrame(
        {
            "step": range(len(specs)),
            "cau": [s.cau for s in specs],
            "start_beat": starts,
            "n_beats": [s.n_beats for s in specs],
            "start_s": [round(float(beat_times[b]), 2) for b in starts]
            if beat_times is not None
            else [None] * len(specs),
            "warnings": [", ".join(by_pos.get(i, [])) for i in range(len(specs))],
        }
    )


STEPS_TABLE_CSS = (
    ".choreo-steps-table{max-height:400px;overflow:auto;border:1px solid rgba(49,51,63,.2);border-radius:.5rem}"
    ".choreo-steps-table table{border-collapse:collapse;width:100%;font-size:14px}"
    ".choreo-steps-table th{position:sticky;top:0;background:#f8f9fb;text-align:left;font-weight:400;color:#555}"
    ".choreo-steps-table th,.choreo-steps-table td{padding:4px 8px;border-bottom:1px solid rgba(49,51,63,.1)}"
    ".choreo-steps-table .num{text-align:right;font-variant-numeric:tabular-nums}"
)


def steps_table_html(df: pd.DataFrame) -> str:
    """The steps as a plain HTML table, scrolling past 400 px with its header kept.

    Not ``st.dataframe``: the Edit view only shows the steps (edits go through the
    figure and the buttons), and the grid's script modules (about 1.5 MB) cost a
    first load of the 5-minute track about 0.4 s of the browser's time.
    """
    numeric = [pd.api.types.is_numeric_dtype(df[c]) for c in df.columns]
    head = "".join(
        f"<th class='num'>{html.escape(str(c))}</th>" if n else f"<th>{html.escape(str(c))}</th>"
        for c, n in zip(df.columns, numeric)
    )

    def cell(v, num: bool) -> str:
        if v is None or (isinstance(v, float) and np.isnan(v)):
            text = ""
        else:
            text = f"{v:.2f}" if isinstance(v, float) else html.escape(str(v))
        return f"<td class='num'>{text}</td>" if num else f"<td>{text}</td>"

    body = "".join(
        "<tr>" + "".join(cell(v, n) for v, n in zip(row, numeric)) + "</tr>" for row in df.itertuples(index=False)
    )
    return (
        f"<style>{STEPS_TABLE_CSS}</style>"
        f"<div class='choreo-steps-table'><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>"
    )


WARNING_WORDS = {
    "no_mocap": "without motion capture",
    "beyond_audio": "beyond the audio",
    "wrong_type": "of another dance type",
    "unknown_cau": "not in the library",
    "clip_beats": "with beats unlike their clip's",
    "cau_beats": "with beats unlike the library's",
}


def steps_section(specs, beat_times, warnings) -> None:
    """The heading with the dance's length, the warnings and the table (``beat_times`` [s] per dance beat, or None)."""
    st.markdown(f"**Steps** - {len(specs)} steps, {int(sum(s.n_beats for s in specs))} beats")
    if warnings:
        # One line, the list behind it: a dance full of CAUs without mocap must not push the steps off the screen.
        counts: dict[str, int] = {}
        for w in warnings:
            counts[w.code] = counts.get(w.code, 0) + 1
        line = "; ".join(
            f"{n} step{'s' if n != 1 else ''} {WARNING_WORDS.get(c, c)}" if c != "beyond_audio" else WARNING_WORDS[c]
            for c, n in counts.items()
        )
        what = f"{len(warnings)} warning{'s' if len(warnings) != 1 else ''}: {line}"
        with st.expander(what, expanded=False, icon=":material/warning:"):
            for w in warnings:
                st.markdown(f"- {plain(w.message)}")
    st.html(steps_table_html(steps_frame(specs, beat_times, warnings)))
