"""The Preview's dance made by the motion stage: clips time-warped to the grid, junctions filled by a motion run.

Where the plain preview (:mod:`choreo.annotator.preview`) joins joint centres
with a 0.2 s linear blend, this one runs the toolkit's second stage
(:mod:`choreo.baselines.motion`): each step's clip as joint rotations,
time-warped so its beats land on the dance's beats, its root continued from
the previous clip, NIL and no-motion steps holding the pose, and every
junction inpainted by a trained run (``choreo motion train``). The dance is
made at the run's frame rate (its windows count frames at that rate) and
resampled to the preview's.

Motion runs are found where the Model draft finds CAU runs: the folders with a
``run.json`` under ``$CHOREO_RUNS`` (default ``./runs``; the variable may name
one run), keeping those whose ``run.json`` says it is a motion run.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from choreo.baselines.motion.blending import apply_transitions
from choreo.baselines.motion.clips import MotionError, load_clip_library
from choreo.baselines.motion.io import RUN_FILE, is_motion_run
from choreo.baselines.motion.sequence import assemble, resample, step_timings
from choreo.baselines.motion.train import InpaintRun
from choreo.dataset.choreography import StepSpec
from choreo.dataset.mocap.assemble import PREVIEW_FPS
from choreo.dataset.store import Dataset

NO_MOTION = ("NIL", "HOLD", "START")


def runs_folder() -> Path:
    return Path(os.environ.get("CHOREO_RUNS", "runs"))


def find_motion_runs() -> list[Path]:
    """Motion runs under :func:`runs_folder` (see the module docstring), sorted by path."""
    root = runs_folder()
    found = [root] if (root / RUN_FILE).is_file() else []
    if root.is_dir():
        found += sorted(p.parent for p in root.glob(f"*/{RUN_FILE}"))
    return [d for d in found if is_motion_run(d)]


@dataclass(frozen=True, kw_only=True)
class LearnedPreview:
    """The dance as drawable joint centres, with what was held instead of moved."""

    points_mm: np.ndarray  # (n_frames, n_joints, 3) [mm], z up
    joints: tuple[str, ...]
    bones: list[tuple[int, int]]  # (parent, child) joint indices
    frame_rate_hz: float
    n_junctions: int  # junctions the run filled
    transition: str = ""  # what filled them, in words (which method, and why)
    held: tuple[str, ...]  # CAUs without a usable clip (their steps hold the pose)
    notes: tuple[str, ...]  # why each was held


def check_layout(run: InpaintRun, joints: tuple[str, ...], parents: tuple[int, ...]) -> None:
    """Raise MotionError when the run was trained on another skeleton layout than the clips'."""
    if tuple(run.joints) != tuple(joints) or tuple(run.parents) != tuple(parents):
        raise MotionError(
            f"the motion run was trained on another skeleton layout ({len(run.joints)} joints "
            f"{list(run.joints[:4])}...) than the clips ({len(joints)} joints {list(joints[:4])}...)"
        )


def learned_preview(
    ds: Dataset,
    specs: Sequence[StepSpec],
    beat_times_s: np.ndarray,
    run: InpaintRun,
    fps: float = PREVIEW_FPS,
    run_dir: Path | None = None,
) -> LearnedPreview:
    """The dance of ``specs`` on ``beat_times_s`` (budget + 1,) [s] with the junctions filled, at ``fps``.

    With ``run_dir`` (the run's folder) the junctions get what ``choreo synthesize`` gives them by default: the
    method that ranks first on the run's real-junction table (``junctions.json``; the cubic fill without one),
    each span moved to the chosen cut; without it, the run's model over its spans. ``transition`` says which.
    Raises MotionError when no step has a usable clip or the run fits another skeleton layout.
    """
    steps = [(s.cau, int(s.n_beats)) for s in specs]
    timings = step_timings(steps, np.asarray(beat_times_s, dtype=np.float64), 0)
    library = load_clip_library(ds, sorted({c for c, _ in steps if c not in NO_MOTION}))
    check_layout(run, library.joints, library.parents)
    dance = assemble(timings, library, fps=run.fps)
    if run_dir is None:
        model, how, margin = run.transition(), "the learned transitions of the run", 0
    else:
        from choreo.baselines.motion.synthesize import DEFAULT_CUT_MARGIN, choose_transition

        notes: list[str] = []
        model, how = choose_transition(
            "best", Path(run_dir), library.joints, library.parents, run.fps, run.config.mask_frames, notes
        )
        margin = DEFAULT_CUT_MARGIN
    dance = resample(apply_transitions(dance, model, margin), fps)
    held = tuple(sorted({c for c, _ in steps if c not in NO_MOTION and c not in library.clips}))
    return LearnedPreview(
        points_mm=dance.joint_centres_mm(),
        joints=dance.joints,
        bones=[(p, j) for j, p in enumerate(dance.parents) if p >= 0],
        frame_rate_hz=dance.fps,
        n_junctions=len(dance.junctions),
        transition=how,
        held=held,
        notes=dance.notes,
    )
