"""Predicting a CAU sequence for a music file, and writing it as a draft for annotators to correct.

Free (the model chooses where the dance starts and ends) or over a span the user
chooses (``start_s``, ``end_s``, each snapped to the nearest beat of the track's
grid): the practical case, "dance from here to here".
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from choreo.baselines.cau.data import TrackMusic, frame_features
from choreo.baselines.cau.generate import DEFAULT_METHOD, MBR_SAMPLES, Bounds, Generated, generate
from choreo.baselines.cau.priors import DEFAULT_TIMING, NO_TIMING, TimingSettings
from choreo.baselines.cau.train import Run, load_run
from choreo.dataset.media import MediaError, decode_audio
from choreo.dataset.music.extract import TrackingSettings, extract, track_beats
from choreo.dataset.music.pipeline import DEFAULT_BEATS_PER_BAR
from choreo.dataset.music.placement import nearest_beat
from choreo.dataset.store import DatasetError
from choreo.dataset.timebase import MIN_AUDIO_S


@dataclass
class Prediction:
    steps: list[tuple[str, int, int, float]]  # (token, grid beat, beats, time s)
    start_beat: int
    ended_by: str
    features_s: float
    generate_s: float
    settings: str  # the run and generation settings, as recorded in a draft's comment
    track_id: str | None = None
    choreography_id: str | None = None
    music: TrackMusic | None = field(default=None, repr=False)


def _nearest_beat(music: TrackMusic, t_s: float, what: str) -> int:
    g = music.grid_s
    if not g[0] - 1.0 <= t_s <= g[-1] + 1.0:
        raise DatasetError(f"{what} {t_s:.2f} s is outside the music's beats ({g[0]:.2f}-{g[-1]:.2f} s)")
    return nearest_beat(g, t_s)


def span_bounds(music: TrackMusic, start_s: float | None, end_s: float | None) -> Bounds:
    """The generation bounds for a span given in seconds (either end may be left to the model)."""
    if start_s is not None and end_s is not None and end_s <= start_s:
        raise DatasetError(f"the span's end {end_s:.2f} s is not after its start {start_s:.2f} s")
    sb = _nearest_beat(music, start_s, "start") if start_s is not None else None
    eb = _nearest_beat(music, end_s, "end") if end_s is not None else None
    if sb is not None and eb is not None and eb <= sb:
        raise DatasetError(f"the span {start_s:.2f}-{end_s:.2f} s holds no whole beat of the music")
    return Bounds(start_beat=sb, end_beat=eb)


def predict_music(
    run: Run,
    tm: TrackMusic,
    dance_type: str,
    method: str = DEFAULT_METHOD,
    seed: int = 0,
    temperature: float = 1.0,
    start_s: float | None = None,
    end_s: float | None = None,
    run_name: str = "",
    no_repeat: int = 0,
    timing: TimingSettings = DEFAULT_TIMING,
) -> tuple[Generated, str]:
    """Generate for a track's music; returns the dance and the settings line recorded with it. ``timing``: the start,
    length and repeat priors (:mod:`choreo.baselines.cau.priors`; by default ``DEFAULT_TIMING``, as every caller
    that passes nothing: ``choreo predict``, ``choreo synthesize``, the annotator's model draft)."""
    if run.split.dance_types and dance_type not in run.split.dance_types:
        raise DatasetError(
            f"{run_name or 'the run'}: the model was trained on dance types {run.split.dance_types}, not {dance_type!r}"
        )
    bounds = span_bounds(tm, start_s, end_s)
    try:
        gen = generate(
            run.model,
            run.vocab,
            tm,
            dance_type,
            method=method,
            bounds=bounds,
            seed=seed,
            temperature=temperature,
            no_repeat=no_repeat,
            timing=timing,
            **run.decoding(),
        )
    except ValueError as exc:
        raise DatasetError(f"{run_name}: {exc}") from None
    span = (
        "free"
        if start_s is None and end_s is None
        else f"span {'model' if start_s is None else f'{start_s:.2f}'}-{'model' if end_s is None else f'{end_s:.2f}'} s"
    )
    settings = (
        f"run {run_name} ({run.train_config.model}, trained on dataset {run.manifest_checksum[:12]}"
        + (f", n-gram weight {run.lm_weight:g}" if run.lm is not None else "")
        + f"), {method}"
        + (f" seed {seed} temperature {temperature}" if method in ("sample", "mbr") else "")
        + (f" of {MBR_SAMPLES} samples" if method == "mbr" else "")
        + (f", no {no_repeat}-gram repeated" if no_repeat else "")
        + (f", {timing.describe()}" if timing != NO_TIMING else "")
        + f", {span}"
    )
    return gen, settings


def predict_file(
    run_dir: Path,
    music: Path,
    dance_type: str,
    method: str = DEFAULT_METHOD,
    seed: int = 0,
    temperature: float = 1.0,
    into: Path | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    no_repeat: int = 0,
    timing: TimingSettings = DEFAULT_TIMING,
) -> Prediction:
    run = load_run(run_dir)
    if run.split.dance_types and dance_type not in run.split.dance_types:
        raise DatasetError(
            f"{run_dir}: the model was trained on dance types {run.split.dance_types}, not {dance_type!r}"
        )
    t0 = time.perf_counter()
    if into is not None:
        from choreo.baselines.cau.data import track_music
        from choreo.dataset.music.pipeline import run_features
        from choreo.dataset.store import Dataset
        from choreo.dataset.tracks import add_track

        ds = Dataset.open(into)
        track = add_track(ds, music, dance_type)
        s = run_features(ds, [track.track_id], workers=1)
        if s.failed:
            raise DatasetError(s.failed[0].error)
        tm = track_music(ds, track.track_id)
    else:
        try:
            samples, rate = decode_audio(music)
        except MediaError as exc:
            raise DatasetError(str(exc)) from None
        if len(samples) / rate < MIN_AUDIO_S:
            raise DatasetError(
                f"{music}: {len(samples) / rate:.1f} s of music is shorter than the model's {MIN_AUDIO_S:.0f} s window"
            )
        act = extract(samples, rate)
        lo, hi = run.tempo.get(dance_type, (60.0, 180.0))
        bpb = DEFAULT_BEATS_PER_BAR[dance_type]
        tr = track_beats(act, TrackingSettings(lo, hi, bpb))
        if len(tr.beat_times_s) < 2:
            raise DatasetError(f"{music}: no beats detected")
        tm = TrackMusic(
            "music",
            tr.beat_times_s,
            tr.beat_in_bar.astype(np.int64),
            bpb,
            frame_features(act.beat, act.onset, act.downbeat, act.chroma),
        )
    features_s = time.perf_counter() - t0
    t = time.perf_counter()
    gen, settings = predict_music(
        run,
        tm,
        dance_type,
        method,
        seed,
        temperature,
        start_s,
        end_s,
        run_name=str(run_dir),
        no_repeat=no_repeat,
        timing=timing,
    )
    gen_s = time.perf_counter() - t
    pred = Prediction(gen.steps(tm), gen.start_beat, gen.ended_by, features_s, gen_s, settings, music=tm)
    if into is not None:
        pred.track_id, pred.choreography_id = (
            track.track_id,
            write_draft(ds, track.track_id, run.train_config.model, pred),
        )
    return pred


def write_draft(ds, track_id: str, model: str, pred: Prediction) -> str:
    """The prediction as a draft dance by ``model:<name>``, its comment naming the run and settings."""
    from choreo.dataset.choreography import StepSpec, create_choreography

    if not pred.steps:
        raise DatasetError("the model generated no CAU to write")
    start_s = pred.music.beat_time(pred.start_beat)
    last = pred.steps[-1]
    end_s = pred.music.beat_time(last[1] + last[2])
    cid = f"PRED_{track_id}_{model}_{int(time.time())}"
    create_choreography(
        ds,
        cid,
        cid,
        track_id,
        f"model:{model}",
        [StepSpec(t, n) for t, _, n, _ in pred.steps],
        start_s=start_s,
        end_s=end_s,
        status="draft",
        comment=f"predicted ({pred.settings}); correct it",
        actor=f"model:{model}",  # the origin: a model's draft, allowed where the dataset has accounts
    )
    return cid
