"""Making a study: for each song, the dance of every system, rendered to one video per trial with the song's
music (``choreo study create``).

Systems:

- ``expert``: the song's annotated dance (its current revision), the hidden reference;
- ``anchor``: the low anchor, CAUs of the song's dance type drawn at random (seeded) from those
  with a clip, laid from the expert's first beat until they fill as many beats;
- a Music2Quater run folder (``NAME=RUN``): the direct baseline's motion for the song's music over
  the expert's span (:mod:`choreo.baselines.motion.music2quater`);
- a CAU run folder (``NAME=RUN`` to name it, ``RUN:MOTION`` for an inpainting run at the
  junctions): the run's prediction for the song's music and dance type, over the span of the
  song the expert's dance covers (``span="expert"``, so every system dances the same stretch of
  music) or where the model chooses to start and end (``span="free"``).

Every dance becomes motion as ``choreo synthesize`` makes it (:mod:`choreo.baselines.motion.sequence`;
linear blending over ``blend_frames`` at the junctions unless a motion run is given) and is
drawn by :mod:`choreo.baselines.motion.video` with one camera per song (:func:`camera_for` over
the song's dances) and without step names. A trial whose clips move the dancer for less than
:data:`MIN_MOTION_SHARE` of the song is reported with the reason (CAUs without a clip, a dance
shorter than the song); ``strict`` refuses the study then, before any video is rendered.

The study is built in a temporary folder beside ``out`` and renamed into place when every
video is written: a failure leaves no study folder.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from choreo.baselines.study.design import ANCHOR, REFERENCE, Song, Study, System, Trial, blinded_trials
from choreo.baselines.study.io import VIDEO_DIR, StudyError, study_problem, write_study
from choreo.dataset.store import Dataset, utc_now

MIN_MOTION_SHARE = 0.5
SPANS = ("expert", "free")  # where a model dances: over the expert dance's span of the song, or where it chooses
DEFAULT_FPS = 30.0


@dataclass
class Created:
    study: Study
    folder: Path
    low_motion: list[str] = field(default_factory=list)  # trials under MIN_MOTION_SHARE, with why
    notes: list[str] = field(default_factory=list)
    motion_s: float = 0.0  # making the dances [s]
    render_s: float = 0.0  # drawing and encoding the videos [s]


def parse_systems(specs: list[str], anchor: bool = True) -> list[System]:
    """Systems from ``--systems`` items (see the module docstring); the reference first, the anchor added unless
    ``anchor`` is off."""
    out: list[System] = []
    for spec in specs:
        spec = spec.strip()
        if not spec:
            continue
        if spec == REFERENCE:
            out.append(System(system=REFERENCE, kind="expert"))
            continue
        if spec == ANCHOR:
            out.append(System(system=ANCHOR, kind="anchor"))
            continue
        name, _, path = spec.rpartition("=")
        run, _, motion = path.partition(":")
        if not Path(run, "run.json").is_file():
            raise StudyError(
                f"--systems: {spec!r} is not expert, anchor or a CAU run folder ({run}/run.json is missing)"
            )
        if motion and not Path(motion).is_dir():
            raise StudyError(f"--systems: {spec!r}: the motion run {motion} is not a folder")
        kind = "music2quater" if _run_kind(Path(run)) == "music2quater" else "cau_run"
        if kind == "music2quater" and motion:
            raise StudyError(f"--systems: {spec!r}: a Music2Quater run makes its own motion; it takes no motion run")
        out.append(System(system=name or Path(run).name, kind=kind, run=run, motion_run=motion or None))
    names = [s.system for s in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise StudyError(f"--systems: {dup[0]!r} is given twice; name runs apart with NAME=RUN")
    if REFERENCE not in names:
        out.insert(0, System(system=REFERENCE, kind="expert"))
    if anchor and ANCHOR not in names:
        out.append(System(system=ANCHOR, kind="anchor"))
    return out


def _run_kind(run: Path) -> str:
    import json

    try:
        return str(json.loads((run / "run.json").read_text(encoding="utf-8")).get("kind", ""))
    except (OSError, ValueError, AttributeError):
        return ""


def _music2quater(ds: Dataset, system: System, song: str, span_s: tuple[float, float], library):
    """The Music2Quater run's motion for the song's music over ``span_s`` (one step, moved throughout)."""
    from choreo.baselines.cau.data import track_music
    from choreo.baselines.motion.music2quater import load_music2quater, music_at_frames
    from choreo.baselines.motion.sequence import DanceMotion

    run = load_music2quater(Path(system.run or ""))
    if tuple(run.joints) != tuple(library.joints):
        raise StudyError(
            f"{system.run}: the Music2Quater run was trained on another skeleton ({len(run.joints)} joints) than the "
            f"dataset's clips ({len(library.joints)} joints)"
        )
    fps = run.config.fps
    n = max(int(round((span_s[1] - span_s[0]) * fps)), 1)
    quat, root = run.generate(music_at_frames(track_music(ds, song).features, span_s[0], n, fps))
    return DanceMotion(
        joints=tuple(run.joints),
        parents=tuple(run.parents),
        offsets_mm=library.offsets_mm,
        local_quat=quat,
        root_position_mm=root,
        fps=fps,
        start_s=span_s[0],
        step_of_frame=np.zeros(n, dtype=np.int64),
        junctions=(),
        clip_steps=(True,),
    )


@dataclass
class _Dance:
    steps: list[tuple[str, int]]
    start_beat: int


def _expert(ds: Dataset, song: str, grids: set[str]) -> _Dance:
    from choreo.baselines.cau.data import current_dances

    dances = [d for d in current_dances(ds, grids) if d.track_id == song]
    if not dances:
        raise StudyError(f"{ds.root}: song {song} has no annotated dance to be the reference")
    d = sorted(dances, key=lambda d: (d.status != "approved", d.name))[0]
    if d.start_beat is None:
        raise StudyError(f"{ds.root}: song {song} has no beat grid; run 'choreo features {ds.root}'")
    return _Dance(list(zip(d.caus, d.n_beats)), int(d.start_beat))


def _anchor(ds: Dataset, dance_type: str, expert: _Dance, have_clip: set[str], seed: int) -> _Dance:
    caus = ds.read("caus")
    pool = caus[(caus["dance_type"] == dance_type) & caus["cau"].isin(have_clip)].sort_values("cau")
    if pool.empty:
        raise StudyError(f"{ds.root}: no CAU of dance type {dance_type} has a clip to draw the low anchor from")
    rng = np.random.default_rng(seed)
    need, steps = sum(n for _, n in expert.steps), []
    while sum(n for _, n in steps) < need:
        r = pool.iloc[int(rng.integers(len(pool)))]
        steps.append((str(r.cau), int(r.n_beats)))
    return _Dance(steps, expert.start_beat)


def _predicted(
    ds: Dataset, system: System, song: str, dance_type: str, seed: int, span_s: tuple[float, float] | None
) -> _Dance:
    from choreo.baselines.cau.data import track_music
    from choreo.baselines.cau.predict import predict_music
    from choreo.baselines.cau.train import load_run

    run = load_run(Path(system.run or ""))
    start_s, end_s = span_s if span_s is not None else (None, None)
    gen, _ = predict_music(
        run, track_music(ds, song), dance_type, seed=seed, start_s=start_s, end_s=end_s, run_name=str(system.run)
    )
    steps = [(str(t), int(n)) for t, n in zip(gen.tokens, gen.n_beats)]
    if not steps:
        raise StudyError(f"{system.run}: the model generated no step for song {song} ({gen.ended_by})")
    return _Dance(steps, int(gen.start_beat))


def motion_share(dance, song_s: float) -> float:
    """The share of the song's ``song_s`` seconds in which a clip moves the dancer."""
    moved = np.zeros(dance.n_frames, dtype=bool)
    steps = np.asarray(dance.step_of_frame)
    for i, m in enumerate(dance.clip_steps):
        if m:
            moved |= steps == i
    return float(min(moved.sum() / dance.fps / song_s, 1.0)) if song_s > 0 else 0.0


def create_study(
    ds_path: Path,
    out: Path,
    songs: list[str],
    systems: list[System],
    *,
    seed: int = 0,
    fps: float = DEFAULT_FPS,
    size_px: tuple[int, int] = (640, 480),
    blend_frames: int = 32,
    span: str = "expert",
    strict: bool = False,
    name: str | None = None,
    log=None,
) -> Created:
    """Make the study folder ``out`` (see the module docstring)."""
    from choreo.baselines.cau.data import tracks_with_features
    from choreo.baselines.motion.blending import apply_transitions
    from choreo.baselines.motion.clips import load_clip_library
    from choreo.baselines.motion.io import write_video
    from choreo.baselines.motion.sequence import assemble, resample, step_timings
    from choreo.baselines.motion.synthesize import DEFAULT_CUT_MARGIN, choose_transition
    from choreo.baselines.motion.video import VideoConfig, camera_for, render_frames
    from choreo.dataset.music.pipeline import load_grid

    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise StudyError(f"{out}: exists and is not an empty folder; give a new folder for the study")
    if not songs:
        raise StudyError("--songs: give at least one track")
    if span not in SPANS:
        raise StudyError(f"--span must be one of {', '.join(SPANS)}, got {span!r}")
    if not fps > 0:
        raise StudyError(f"--fps must be positive, got {fps}")
    ds = Dataset.open(ds_path)
    tracks = ds.read("tracks").set_index("track_id")
    unknown = [s for s in songs if s not in tracks.index]
    if unknown:
        raise StudyError(f"{ds.root}: no track {unknown[0]!r} (tracks: {', '.join(sorted(tracks.index)[:8])}...)")
    if len(set(songs)) < len(songs):
        raise StudyError("--songs: a track is given twice")
    grids = tracks_with_features(ds) | set(ds.read("beats")["track_id"])
    library = load_clip_library(ds)
    have_clip = set(library.clips)
    say = log or (lambda _m: None)
    t0 = time.perf_counter()
    song_recs, dances, notes = [], {}, []
    for i, song in enumerate(songs):
        row = tracks.loc[song]
        dance_type = str(row["dance_type"])
        song_s = float(row["duration_s"])
        song_recs.append(Song(song=song, title=str(row["title"]), dance_type=dance_type, duration_s=song_s))
        grid = load_grid(ds, song)[1].times_s
        expert = _expert(ds, song, grids)
        expert_timings = step_timings(expert.steps, grid, expert.start_beat)
        expert_span = (expert_timings[0].start_s, expert_timings[-1].end_s)
        for system in systems:
            if system.kind == "music2quater":
                motion = resample(_music2quater(ds, system, song, expert_span, library), fps)
                dances[(song, system.system)] = (motion, _Dance([], expert.start_beat), "Music2Quater (its own motion)")
                say(f"{song} {system.system}: Music2Quater, {motion.n_frames} frames")
                continue
            if system.kind == "expert":
                made = expert
            elif system.kind == "anchor":
                made = _anchor(ds, dance_type, expert, have_clip, seed + i)
            else:
                made = _predicted(ds, system, song, dance_type, seed, expert_span if span == "expert" else None)
            timings = step_timings(made.steps, grid, made.start_beat)
            motion = assemble(timings, library)
            # The junctions as `choreo synthesize` fills them by default: the best method on the run's real-junction
            # table (the cubic fill without a run), at cuts chosen by pose distance.
            transition, how = choose_transition(
                "best",
                Path(system.motion_run) if system.motion_run else None,
                library.joints,
                library.parents,
                library.frame_rate_hz,
                blend_frames,
                notes,
            )
            motion = resample(apply_transitions(motion, transition, DEFAULT_CUT_MARGIN), fps)
            dances[(song, system.system)] = (motion, made, how)
            say(f"{song} {system.system}: {len(made.steps)} steps, {motion.n_frames} frames")
    motion_s = time.perf_counter() - t0

    order = blinded_trials(songs, [s.system for s in systems], seed)
    trials, low = [], []
    for trial_id, song, system, letter in order:
        motion, made, _ = dances[(song, system)]
        song_s = next(s.duration_s for s in song_recs if s.song == song)
        share = motion_share(motion, song_s)
        why = list(motion.notes)
        if share < MIN_MOTION_SHARE:
            end_s = motion.start_s + motion.n_frames / motion.fps
            reason = (
                "; ".join(why[:3])
                if why
                else f"the dance runs {motion.start_s:.1f}-{end_s:.1f} s of the song's {song_s:.1f} s"
            )
            low.append(
                f"trial {trial_id} ({song}, {system}): clips move the dancer for {share:.0%} of the song, under "
                f"{MIN_MOTION_SHARE:.0%}: {reason}"
            )
        trials.append(
            Trial(
                trial=trial_id,
                song=song,
                system=system,
                blind=letter,
                video=f"{VIDEO_DIR}/{trial_id}.mp4",
                n_steps=len(made.steps),
                motion_share=round(share, 4),
                notes=tuple(why),
            )
        )
    if strict and low:
        raise StudyError(
            f"--strict: {len(low)} trials have too little motion to be judged: " + " | ".join(low) + "; nothing written"
        )
    cfg = VideoConfig(width_px=size_px[0], height_px=size_px[1], show_steps=False)
    anchors = [s.system for s in systems if s.kind == "anchor"]
    study = Study(
        name=name or out.name,
        created_at=utc_now(),
        dataset=str(ds.root),
        dataset_revision=ds.manifest().revision,
        seed=seed,
        systems=tuple(systems),
        songs=tuple(song_recs),
        trials=tuple(sorted(trials, key=lambda t: t.trial)),
        render={
            "fps": fps,
            "width_px": size_px[0],
            "height_px": size_px[1],
            "transitions": {s.system: dances[(songs[0], s.system)][2] for s in systems},
            "camera": "one per song, fitted to every system's dance; follows the dancer",
            "span": span,
        },
        anchor=anchors[0] if anchors else None,
    )
    problem = study_problem(study)
    if problem:
        raise StudyError(f"{out}: {problem}")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    t1 = time.perf_counter()
    try:
        (tmp / VIDEO_DIR).mkdir()
        for song in songs:
            audio = ds.resolve(str(tracks.loc[song, "path"]))
            song_trials = [t for t in study.trials if t.song == song]
            camera = camera_for([dances[(song, t.system)][0] for t in song_trials], cfg)
            for t in song_trials:
                motion = dances[(song, t.system)][0]
                frames = render_frames(motion, [], VideoConfig(**(cfg.__dict__ | {"label": t.blind})), camera)
                write_video(tmp / t.video, frames, size_px, motion.fps, audio)
                say(f"{t.video}: {song}, {t.blind}")
        write_study(tmp, study)
        if out.exists():
            out.rmdir()  # empty, checked above
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return Created(study, out, low, notes, motion_s, time.perf_counter() - t1)
