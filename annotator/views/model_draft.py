"""The Edit view's model draft: ask a trained CAU run for a draft of a span of dance beats, show it in the figure's
draft lane, take it step by step or all at once (the revision's comment names the run and its settings)."""

from __future__ import annotations

import os
from pathlib import Path

import streamlit as st

from choreo.annotator import session, state, widgets
from choreo.annotator.text import plain, plain_code
from choreo.dataset.editing import Place
from choreo.dataset.music.placement import extend_beat_times
from choreo.dataset.store import DatasetError


def find_runs() -> list[Path]:
    """Trained CAU runs (directories with a run.json) under $CHOREO_RUNS, default ./runs; the variable may name one
    run. Motion runs there are the Preview's (:func:`choreo.annotator.motion_preview.find_motion_runs`)."""
    from choreo.baselines.motion.io import is_motion_run

    root = Path(os.environ.get("CHOREO_RUNS", "runs"))
    found = [root] if (root / "run.json").is_file() else []
    if root.is_dir():
        # not hidden folders: a run being written, or the old one of a run replaced, lives beside it as .NAME.*
        found += sorted(p.parent for p in root.glob("*/run.json") if not p.parent.name.startswith("."))
    return [p for p in found if not is_motion_run(p)]


def _ask_model(
    cid: str, run_dir: str, track_id: str, dance_type: str, start_s: float, end_s: float, offset: int
) -> None:
    from choreo.baselines.cau.data import track_music
    from choreo.baselines.cau.predict import predict_music
    from choreo.baselines.cau.train import load_run

    error = widgets.MODEL_ERROR.of(cid)
    error.pop()
    try:
        run = load_run(Path(run_dir))
        tm = track_music(state.dataset(), track_id)
        gen, settings = predict_music(run, tm, dance_type, start_s=start_s, end_s=end_s, run_name=run_dir)
    except (DatasetError, OSError, ValueError) as exc:
        error.set(str(exc))
        return
    # Waits need no placing (a step past the end brings its own); steps before the dance's start cannot go in.
    steps = [
        (str(tok), int(gb) - offset, int(n)) for tok, gb, n, _ in gen.steps(tm) if tok not in ("NIL", "SOD", "EOD")
    ]
    widgets.MODEL_DRAFT.of(cid).set({"settings": settings, "steps": [x for x in steps if x[1] >= 0]})


def _take_draft(ds, cid: str, ctx: session.SaveContext, autosave: bool, how: str) -> None:
    d = widgets.MODEL_DRAFT.of(cid).get()
    if not d or not d["steps"]:
        return
    take = d["steps"] if how == "all" else d["steps"][:1]
    ops = tuple(Place(c, n, b) for c, b, n in take)
    what = (
        f"{len(take)} steps of the model draft"
        if how == "all"
        else f"model draft step {take[0][0]} at beat {take[0][1]}"
    )
    session.accept_draft(ds, cid, ctx, autosave, ops, f"accepted {what} ({d['settings']})")


def model_draft_panel(
    ds, tr, e: session.Edit, ctx: session.SaveContext, grid, place, beat_times, autosave: bool
) -> None:
    """Ask a trained run for a draft of a span, see it in the figure, take it step by step or all at once."""
    cid = e.choreography_id
    draft = widgets.MODEL_DRAFT.of(cid)
    with st.expander("Model draft", expanded=bool(draft.get())):
        runs = find_runs()
        if not runs:
            train = f"choreo train cau {state.dataset().root} --model choreonet -o runs/choreonet"
            st.info(
                f"No trained run found under {plain(os.environ.get('CHOREO_RUNS', 'runs'))} (set CHOREO_RUNS to the "
                f"folder of your runs). Train one with {plain_code(train)} (`--model ngram` trains in seconds)."
            )
            return
        m1, m2, m3 = st.columns([2, 1, 1])
        names = [str(r) for r in runs]
        # the run is the person's, whatever the dance
        widgets.MODEL_RUN.restore(names[0], valid=lambda v: v in names)
        run = widgets.MODEL_RUN.remember(m1.selectbox("Run", names, key=widgets.MODEL_RUN.name))
        n_beats = sum(s.n_beats for s in e.history.present)
        widgets.MODEL_FROM.restore(int(widgets.AT_BEAT.get()), cid, valid=lambda v: 0 <= v <= 100000)
        lo = widgets.MODEL_FROM.remember(
            m2.number_input("from dance beat", 0, 100000, key=widgets.MODEL_FROM.name), cid
        )
        widgets.MODEL_TO.restore(int(max(lo + 16, n_beats)), cid, valid=lambda v: 1 <= v <= 100000)
        hi = widgets.MODEL_TO.remember(m3.number_input("to dance beat", 1, 100000, key=widgets.MODEL_TO.name), cid)
        bt = extend_beat_times(beat_times, int(max(hi, lo) + 1))
        st.button(
            "Ask the model for a draft of this span",
            key="model_ask",
            disabled=hi <= lo,
            on_click=_ask_model,
            args=(
                cid,
                run,
                str(tr["track_id"]),
                str(tr["dance_type"]),
                float(bt[int(lo)]),
                float(bt[int(hi)]),
                place.offset_beat,
            ),
        )
        if error := widgets.MODEL_ERROR.of(cid).get():
            st.error(plain(error))
        d = draft.get()
        if d:
            st.caption(
                f"Draft ({plain(d['settings'])}), shown in the figure's draft lane: "
                + ", ".join(f"{plain(c)} at beat {b} ({n})" for c, b, n in d["steps"][:12])
                + (" ..." if len(d["steps"]) > 12 else "")
            )
            a1, a2, a3 = st.columns(3)
            can = bool(ctx.annotator) and e.conflict is None and bool(d["steps"])
            a1.button(
                "Accept the next step",
                key="model_next",
                disabled=not can,
                on_click=_take_draft,
                args=(ds, cid, ctx, autosave, "next"),
            )
            a2.button(
                "Accept all",
                key="model_all",
                type="primary",
                disabled=not can,
                on_click=_take_draft,
                args=(ds, cid, ctx, autosave, "all"),
            )
            a3.button(
                "Discard the draft",
                key="model_discard",
                on_click=draft.pop,
            )
