"""The Preview view: the dance as a skeleton animation driven by the music's player; each clip time-warped to its
beats and joined with a linear blend, or, with a motion run, its junctions filled by the run's learned transitions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import plotly.graph_objects as go
import streamlit as st

from choreo.annotator import session, state, widgets
from choreo.annotator.figures import fit_3d
from choreo.annotator.text import plain, plain_html
from choreo.dataset.store import DatasetError


@st.cache_data(show_spinner="Filling the transitions with the motion run...", max_entries=8)
def _learned_preview(root: str, revision: int, steps: tuple, beat_times: tuple, run_path: str, mtime_ns: int):
    """The motion stage's preview, cached per dataset revision, steps, grid and version of the run's files."""
    from choreo.annotator.motion_preview import learned_preview
    from choreo.dataset.choreography import StepSpec
    from choreo.dataset.store import Dataset

    run = state.motion_run(run_path)
    specs = [StepSpec(c, n) for c, n in steps]
    return learned_preview(
        Dataset.open(root), specs, np.asarray(beat_times, dtype=np.float64), run, run_dir=Path(run_path)
    )


def preview_transitions() -> tuple[str, bool]:
    """The Preview's motion run (a folder; default the first found under $CHOREO_RUNS) and whether to use it."""
    from choreo.annotator.motion_preview import find_motion_runs, runs_folder

    if not widgets.PREVIEW_RUN.present:  # the tab's choice: the widgets' own state goes when another view is shown
        found = find_motion_runs()
        widgets.PREVIEW_RUN.set(str(found[0]) if found else "")
        widgets.PREVIEW_LEARNED.set(True)
    c1, c2 = st.columns([3, 1])
    run = c1.text_input(
        "Motion run",
        key=widgets.PREVIEW_RUN_FIELD.name,
        **({} if widgets.PREVIEW_RUN_FIELD.present else {"value": widgets.PREVIEW_RUN.get()}),
        placeholder=f"a folder written by choreo motion train (none found under {runs_folder()})",
        help="The transitions model that fills each junction (`choreo motion train DS -o runs/inpaint`). The first "
        "motion run under $CHOREO_RUNS (default ./runs) is chosen by itself; empty: the 0.2 s linear blend.",
    ).strip()
    learned = c2.toggle(
        "Learned transitions",
        key=widgets.PREVIEW_LEARNED_FIELD.name,
        disabled=not run,
        help="Off: the same dance joined with the 0.2 s linear blend, to compare",
        **({} if widgets.PREVIEW_LEARNED_FIELD.present else {"value": widgets.PREVIEW_LEARNED.get()}),
    )
    widgets.PREVIEW_RUN.set(run)
    widgets.PREVIEW_LEARNED.set(bool(learned))
    return run, bool(run) and learned


def _preview_figure(points: np.ndarray, joints: tuple, bones: list, fps: float, title: str) -> go.Figure:
    from choreo.dataset.mocap.plot import animation_figure

    pts = np.asarray(points, dtype=float)
    flat = pts[np.isfinite(pts).all(axis=2)]
    travel_mm = float(np.max(flat[:, :2].max(axis=0) - flat[:, :2].min(axis=0))) if len(flat) else 0.0
    # A dance that crosses the room: the camera follows the dancer, or the whole path would leave them tiny.
    follow = FOLLOW_WINDOW_MM if travel_mm > 1.5 * FOLLOW_WINDOW_MM else None
    fig = animation_figure(points, joints, fps, bones=bones, max_frames=400, title=title, follow_mm=follow)
    fig.update_layout(height=560)
    fit_3d(fig)
    if follow:  # the followed window is a wide, low box: from further back its floor corners stay in view
        fig.update_layout(scene_camera_eye=dict(x=1.5, y=1.5, z=0.45))
    return fig


FOLLOW_WINDOW_MM = 3000.0  # the floor a followed dancer is shown on: arms spread and a step each way


@st.cache_data(show_spinner="Drawing the dance...", max_entries=4)
def _preview_page(
    points: np.ndarray, joints: tuple, bones: list, fps: float, title: str, audio: tuple[str, str, str], start_s: float
) -> str:
    """The synced player's page (figure and music, several MB), drawn once per dance and transitions, so toggling
    between the learned transitions and the blend, or coming back to the view, sends it without drawing it again.
    ``audio`` is (dataset root, track path, sha256): the content is part of the key."""
    from choreo.annotator.synced import synced_player_html
    from choreo.dataset.store import Dataset

    root, path, _ = audio
    ds = Dataset.open(root)
    mime = {".mp3": "audio/mpeg", ".wav": "audio/wav", ".flac": "audio/flac", ".ogg": "audio/ogg"}.get(
        ds.resolve(path).suffix.lower(), "audio/mpeg"
    )
    fig = _preview_figure(points, joints, bones, fps, title)
    return synced_player_html(fig, ds.read_bytes(path), mime, start_s, fps)


def preview_view(ds, t, tr, row, e: session.Edit, beat_times) -> None:
    from choreo.annotator.preview import dance_segments
    from choreo.dataset.mocap.assemble import BLEND_S, assemble

    specs = e.history.present
    if beat_times is None or not specs:
        st.info("Nothing to preview: the dance needs steps and a beat grid.")
        return
    run_path, learned = preview_transitions()
    lp = None
    if learned:
        try:
            lp = _learned_preview(
                str(ds.root),
                ds.manifest().revision,
                tuple((s.cau, int(s.n_beats)) for s in specs),
                tuple(float(b) for b in beat_times),
                str(Path(run_path).resolve()),
                state.run_mtime_ns(run_path),
            )
        except (DatasetError, ValueError, OSError, RuntimeError) as exc:  # MotionError is a DatasetError
            why = str(exc)
            for named in (str(Path(run_path).resolve()), run_path):  # the loader's messages open with the folder
                why = why.removeprefix(f"{named}: ")
            st.warning(
                f"Motion run {plain(run_path)}: {plain(why)}. The preview shows the {BLEND_S:.1f} s linear blend "
                "instead."
            )
    if lp is not None:
        points, joints, bones, fps, held = lp.points_mm, lp.joints, lp.bones, lp.frame_rate_hz, list(lp.held)
        how = (
            "Clips time-warped to their beats on the grid, the root continued from clip to clip, and the "
            f"{lp.n_junctions} junctions filled by {plain(lp.transition)}; "
        )
    else:
        try:
            segs, joints, bones = dance_segments(ds, specs, beat_times, t)
            a = assemble(segs)
        except (ValueError, DatasetError) as exc:
            st.info(f"No preview: {plain(exc)}")
            return
        points, fps = a.points, a.frame_rate_hz
        held = [s.label for s in segs if s.points is None and s.label not in ("NIL", "HOLD", "START")]
        how = f"Clips fitted to their beats on the grid, joined with a {BLEND_S:.1f} s linear blend at each junction; "
    st.caption(how + "the music's player drives the dance: play, pause or seek it and the skeleton follows.")
    if not run_path:
        st.caption(
            "Learned transitions: train a motion run (`choreo motion train DS -o runs/inpaint`) and give its folder "
            "above, or keep it under $CHOREO_RUNS (default ./runs) to have it chosen by itself."
        )
    title = plain_html(f"{row['name']}: {len(specs)} steps, {points.shape[0] / fps:.1f} s")  # plotly reads HTML
    ds_audio = state.dataset()
    if isinstance(tr["sha256"], str) and ds_audio.resolve(str(tr["path"])).exists():
        audio = (str(ds_audio.root), str(tr["path"]), str(tr["sha256"]))
        st.iframe(_preview_page(points, joints, bones, fps, title, audio, float(beat_times[0])), height=720)
    else:
        st.caption("no audio file for this track: the animation plays on its own")
        st.plotly_chart(_preview_figure(points, joints, bones, fps, title), width="stretch", key="preview_fig")
    if held:
        st.caption(f"holding the pose for steps without a clip: {plain(', '.join(sorted(set(held))))}")
