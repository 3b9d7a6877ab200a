"""Music -> CAU sequence -> dance motion -> files: what ``choreo synthesize`` does.

1. features and CAU prediction of a trained run (:func:`choreo.baselines.cau.predict.predict_file`);
2. the steps laid on the music's beats and turned into motion from the dataset's
   clips (:mod:`choreo.baselines.motion.sequence`), at the clips' frame rate;
3. transitions at the junctions, ``blend_frames`` long: by default the method
   that scored best on the real-junction table (:func:`choose_transition`),
   each span first moved to the chosen cut (:mod:`choreo.baselines.motion.cuts`);
4. resampled to ``fps`` and written: the sequence (release JSON), BVH with
   continuous angles, C3D of the joint centres, the HTML player; with ``video``
   also an MP4 of the stick figure with the music (:mod:`choreo.baselines.motion.video`).

Problems that leave part of the dance without motion (CAUs without a clip, a
skeleton that could not be solved, a motion run of another skeleton) do not
stop it: the pose is held there and ``notes`` names them. Problems that leave
nothing to make raise a :class:`~choreo.baselines.motion.clips.MotionError` or a
:class:`~choreo.dataset.store.DatasetError` (exit code 2).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from choreo.baselines.cau.generate import DEFAULT_METHOD
from choreo.baselines.motion.blending import apply_transitions
from choreo.baselines.motion.clips import MotionError, load_clip_library
from choreo.baselines.motion.export import dance_bvh, player_html, release_dance
from choreo.baselines.motion.metrics import (
    BeatAlignment,
    VelocityJumps,
    beat_alignment,
    foot_sliding_mm_s,
    velocity_jumps,
)
from choreo.baselines.motion.sequence import DanceMotion, assemble, resample, step_timings
from choreo.dataset.store import Dataset, DatasetError


@dataclass
class Synthesis:
    dance: DanceMotion
    steps: list[tuple[str, int]]
    paths: dict[str, Path]
    transition: str  # what filled the junctions
    notes: list[str] = field(default_factory=list)
    features_s: float = 0.0
    motion_s: float = 0.0
    beat_alignment: BeatAlignment | None = None
    foot_sliding_mm_s: float = 0.0
    velocity_jumps: VelocityJumps | None = None
    # the same at the first frame of each filled span and the first after it, where the transition meets the clips
    # (a straight line has no jump at the junction in its middle, but stops and restarts every joint there)
    span_end_jumps: VelocityJumps | None = None


DEFAULT_TRANSITION = "cubic"  # best by L2Q on the release's real junctions among the methods that need no run
DEFAULT_CUT_MARGIN = 16  # frames a span may move to the chosen cut [frames at the clips' rate]


def choose_transition(
    transition: str,
    motion_run: Path | None,
    joints: tuple[str, ...],
    parents: tuple[int, ...],
    fps: float,
    span_frames: int,
    notes: list[str],
):
    """(the Transition, what it is in words): ``transition`` by name, or ``'best'``: the method with the lowest
    L2Q on the real-junction table that ``choreo motion evaluate --write`` stored with the motion run (the run
    when it wins), else :data:`DEFAULT_TRANSITION`. A run of another skeleton layout or frame rate is refused
    with a note and the cubic fill used instead."""
    from choreo.baselines.motion.io import read_json
    from choreo.baselines.motion.transitions import METHODS, baseline

    if transition not in (*METHODS, "best"):
        raise MotionError(f"no transition {transition!r}; choose one of {', '.join((*METHODS, 'best'))}")
    run, why = None, ""
    if motion_run is not None:
        from choreo.baselines.motion.train import load_motion_run

        run = load_motion_run(Path(motion_run))
        if tuple(run.joints) != tuple(joints) or run.fps != fps:
            notes.append(
                f"{motion_run}: the motion run was trained on another skeleton layout or frame rate "
                f"({len(run.joints)} joints at {run.fps:g} fps) than the clips ({len(joints)} joints at {fps:g} fps); "
                "it is not used"
            )
            run = None
    name = transition
    if transition == "best":
        table = read_json(Path(motion_run) / "junctions.json") if run is not None else None
        if table and table.get("best") in METHODS and (table["best"] != "inpainting" or run is not None):
            name, why = table["best"], f"best on the real-junction table of {motion_run}"
        else:
            name, why = DEFAULT_TRANSITION, "best on the real-junction table without a trained run"
    if name == "inpainting":
        if run is None:
            notes.append(f"no usable motion run for inpainting; the junctions get the {DEFAULT_TRANSITION} fill")
            name = DEFAULT_TRANSITION
        else:
            return run.transition(span_frames), f"inpainting run {motion_run}" + (f" ({why})" if why else "")
    cfg = run.config if run is not None else None
    model = baseline(name, span_frames, parents, cfg)
    return model, f"{name} over {span_frames} frames" + (f" ({why})" if why else "")


def synthesize(
    music: Path,
    dance_type: str,
    cau_run: Path,
    out: Path,
    motion_run: Path | None = None,
    ds_path: Path | None = None,
    fps: float = 30.0,
    blend_frames: int = 32,
    method: str = DEFAULT_METHOD,
    seed: int = 0,
    video: Path | None = None,
    transition: str = "best",
    cut_margin_frames: int = DEFAULT_CUT_MARGIN,
) -> Synthesis:
    """Make and write a dance for ``music`` (see the module docstring).

    ``video``: also write an MP4 there, last, so that an encoder that is missing or fails (a MotionError naming
    it) leaves the other files written.
    """
    from choreo.baselines.cau.predict import predict_file
    from choreo.baselines.cau.train import load_run
    from choreo.baselines.motion.io import read_music_bytes, write_synthesis

    if not fps > 0:
        raise MotionError(f"output frame rate must be positive, got {fps}")
    audio, mime = read_music_bytes(Path(music))  # before minutes of work: a page needs the music
    run = load_run(Path(cau_run))
    ds_root = Path(ds_path) if ds_path is not None else Path(run.dataset_path) if run.dataset_path else None
    if ds_root is None or not (ds_root / "dataset.json").is_file():
        raise DatasetError(
            f"{cau_run}: the clips come from a dataset; the run names {run.dataset_path or 'none'}"
            f"{' (absent)' if run.dataset_path else ''}: give one with --ds"
        )
    ds = Dataset.open(ds_root)
    t = ds.read_tables(["clips", "c3d_files"])
    stored = set(t["c3d_files"].loc[t["c3d_files"]["sha256"].notna(), "c3d_id"])
    if not t["clips"]["c3d_id"].isin(stored).any():  # refused before the minutes of features and prediction
        raise MotionError(
            f"{ds.root}: no CAU has a usable clip (no clip of a stored C3D file); add clips with 'choreo mocap clip "
            "add'"
        )
    pred = predict_file(Path(cau_run), Path(music), dance_type, method=method, seed=seed)
    if not pred.steps:
        raise MotionError(f"{music}: the CAU model generated no step ({pred.ended_by}); nothing to move")
    t = time.perf_counter()
    steps = [(tok, int(n)) for tok, _, n, _ in pred.steps]
    timings = step_timings(steps, pred.music.grid_s, pred.start_beat)
    library = load_clip_library(ds, sorted({c for c, _ in steps}))
    notes: list[str] = []
    dance = assemble(timings, library)
    notes += list(dance.notes)
    model, how = choose_transition(
        transition, motion_run, library.joints, library.parents, library.frame_rate_hz, blend_frames, notes
    )
    if cut_margin_frames:
        how += f", cuts chosen within {cut_margin_frames} frames"
    dance = resample(apply_transitions(dance, model, cut_margin_frames), fps)
    centres = dance.joint_centres_mm()
    sequence = [
        release_dance(
            f"SYNTH_{dance_type}_{Path(music).stem}", dance_type, steps, timings[0].start_s, timings[-1].end_s
        )
    ]
    page = player_html(
        f"{Path(music).name}: {dance_type} dance, {len(steps)} steps", audio, mime, dance, [c for c, _ in steps]
    )
    paths = write_synthesis(Path(out), sequence, dance_bvh(dance), dance.joints, centres, dance.fps, page)
    res = Synthesis(dance, steps, paths, how, notes, pred.features_s, time.perf_counter() - t)
    res.beat_alignment = beat_alignment(centres, dance.joints, dance.fps, dance.start_s, pred.music.grid_s)
    res.foot_sliding_mm_s = foot_sliding_mm_s(centres, dance.joints, dance.fps)
    res.velocity_jumps = velocity_jumps(centres, dance.fps, dance.junctions)
    half = int(round(model.mask_frames / 2 * dance.fps / library.frame_rate_hz))  # [frames at the output rate]
    res.span_end_jumps = velocity_jumps(centres, dance.fps, [j + k for j in dance.junctions for k in (-half, half)])
    if video is not None:
        from choreo.baselines.motion.io import write_video
        from choreo.baselines.motion.video import VideoConfig, render_frames

        cfg = VideoConfig()
        frames = render_frames(dance, [c for c, _ in steps], cfg)
        paths["video"] = write_video(Path(video), frames, (cfg.width_px, cfg.height_px), dance.fps, Path(music))
    return res
