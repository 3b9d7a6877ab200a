"""Predicting a CAU sequence for a music file, and writing it as a draft for annotators to correct."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from baselines.cau.data import NIL, TrackMusic
from baselines.cau.generate import generate
from baselines.cau.train import load_run
from dataset.media import MediaError, decode_audio
from dataset.music.extract import MIN_AUDIO_S, TrackingSettings, extract, track_beats
from dataset.music.pipeline import DEFAULT_BEATS_PER_BAR
from dataset.store import DatasetError


@dataclass
class Prediction:
    steps: list[tuple[str, int, int, float]]  # (token, grid beat, beats, time s)
    ended_by: str
    features_s: float
    generate_s: float
    track_id: str | None = None
    choreography_id: str | None = None
    music: TrackMusic | None = field(default=None, repr=False)


def predict_file(run_dir: Path, music: Path, dance_type: str, method: str = "greedy", seed: int = 0, temperature: float = 1.0, into: Path | None = None) -> Prediction:
    run = load_run(run_dir)
    if run.split.dance_types and dance_type not in run.split.dance_types:
        raise DatasetError(f"{run_dir}: the model was trained on dance types {run.split.dance_types}, not {dance_type!r}")
    t0 = time.perf_counter()
    if into is not None:
        from dataset.music.pipeline import run_features
        from dataset.store import Dataset
        from dataset.tracks import add_track

        ds = Dataset.open(into)
        track = add_track(ds, music, dance_type)
        s = run_features(ds, [track.track_id], workers=1)
        if s.failed:
            raise DatasetError(s.failed[0].error)
        from baselines.cau.data import track_music

        tm = track_music(ds, track.track_id)
    else:
        try:
            samples, rate = decode_audio(music)
        except MediaError as exc:
            raise DatasetError(str(exc)) from None
        if len(samples) / rate < MIN_AUDIO_S:
            raise DatasetError(f"{music}: {len(samples) / rate:.1f} s of music is shorter than the model's {MIN_AUDIO_S:.0f} s window")
        act = extract(samples, rate)
        lo, hi = run.tempo.get(dance_type, (60.0, 180.0))
        tr = track_beats(act, TrackingSettings(lo, hi, DEFAULT_BEATS_PER_BAR[dance_type]))
        if len(tr.beat_times_s) < 2:
            raise DatasetError(f"{music}: no beats detected")
        tm = TrackMusic("music", tr.beat_times_s, np.stack([act.beat, act.onset], axis=1), act.chroma)
    features_s = time.perf_counter() - t0
    t = time.perf_counter()
    try:
        gen = generate(run.model, run.vocab, tm, dance_type, method=method, seed=seed, temperature=temperature)
    except ValueError as exc:
        raise DatasetError(f"{run_dir}: {exc}") from None
    gen_s = time.perf_counter() - t
    pred = Prediction(gen.steps(tm), gen.ended_by, features_s, gen_s, music=tm)
    if into is not None:
        pred.track_id, pred.choreography_id = track.track_id, _write_draft(ds, track.track_id, run.train_config.model, pred)
    return pred


def _write_draft(ds, track_id: str, model: str, pred: Prediction) -> str:
    from dataset.choreography import StepSpec, create_choreography

    steps = pred.steps
    lead = 0
    while lead < len(steps) and steps[lead][0] == NIL:  # leading waits become the dance's start time
        lead += 1
    body = steps[lead:]
    if not body:
        raise DatasetError("the model generated no CAU to write")
    start_s = body[0][3]
    end_s = pred.music.beat_time(body[-1][1] + body[-1][2])
    cid = f"PRED_{track_id}_{model}_{int(time.time())}"
    create_choreography(ds, cid, cid, track_id, f"model:{model}", [StepSpec(t, n) for t, _, n, _ in body], start_s=start_s, end_s=end_s,
                        status="draft", comment=f"predicted by {model}; correct it")
    return cid
