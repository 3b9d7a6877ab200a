"""The built-in demo dataset: everything synthesised here, nothing downloaded.

Two tracks with a clear beat (a Waltz at 90 bpm in 3/4, a Cha-cha at 120 bpm in
4/4; clicks with accented downbeats over a chord pad), their exact beat grids,
a few CAUs per dance type with clips in synthetic C3D files (the release's 41
Plug-in Gait marker labels, 80 fps, mm, written with ezc3d), and one approved
choreography per track, with NIL waits. It validates without errors.
"""

from __future__ import annotations

import io
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from choreo.dataset.choreography import StepSpec, make_steps
from choreo.dataset.media import probe_c3d
from choreo.dataset.records import NO_MOTION_TOKENS, SPECIAL_TOKENS, Beat, C3dFile, Cau, Choreography, Clip, Track
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import Dataset, DatasetError, utc_time
from choreo.dataset.timebase import RELEASE_MOCAP_FPS, beat_period_s

SAMPLE_RATE_HZ = 22050
MOCAP_FPS = RELEASE_MOCAP_FPS  # the demo records as the release does
SUBJECT = "demo"
PLUG_IN_GAIT_41 = (
    "LFHD RFHD LBHD RBHD C7 T10 CLAV STRN RBAC LSHO LUPA LELB LFRM LWRA LWRB LFIN "
    "RSHO RUPA RELB RFRM RWRA RWRB RFIN LFWT RFWT LBWT RBWT LTHI LKNE LSHN LANK LHEE LTOE LMT5 "
    "RTHI RKNE RSHN RANK RHEE RTOE RMT5"
).split()


@dataclass(frozen=True, kw_only=True)
class DemoTrack:
    track_id: str
    dance_type: str
    title: str
    bpm: float
    beats_per_bar: int
    duration_s: float
    lead_in_s: float  # silence-free intro before the first beat
    caus: tuple[tuple[str, int], ...]  # (CAU, beats)
    sequence: tuple[str, ...]  # the demo choreography


DEMO_TRACKS = (
    DemoTrack(
        track_id="demo-waltz",
        dance_type="W",
        title="Demo Waltz (90 bpm, 3/4)",
        bpm=90.0,
        beats_per_bar=3,
        duration_s=40.0,
        lead_in_s=0.5,
        caus=(("W-0-1", 6), ("W-1-1", 3), ("W-2-1", 3), ("W-3-1", 6), ("W-4-1", 3)),
        sequence=("NIL", "NIL", "NIL", "W-0-1", "W-1-1", "W-2-1", "W-3-1", "W-4-1", "W-1-1", "W-2-1", "W-3-1", "W-0-1"),
    ),
    DemoTrack(
        track_id="demo-chacha",
        dance_type="C",
        title="Demo Cha-cha (120 bpm, 4/4)",
        bpm=120.0,
        beats_per_bar=4,
        duration_s=30.0,
        lead_in_s=0.25,
        caus=(("C-0-1", 8), ("C-1-1", 4), ("C-2-1", 4), ("C-3-1", 8)),
        sequence=("NIL", "NIL", "NIL", "NIL", "C-0-1", "C-1-1", "C-2-1", "C-3-1", "C-1-1", "C-2-1", "C-0-1"),
    ),
)


def beat_times_s(t: DemoTrack) -> np.ndarray:
    """Exact beat times of a demo track [s]."""
    period = beat_period_s(t.bpm)
    n = int(np.floor((t.duration_s - t.lead_in_s) / period - 1e-9)) + 1
    return t.lead_in_s + period * np.arange(n)


def synth_audio(t: DemoTrack, sr: int = SAMPLE_RATE_HZ) -> np.ndarray:
    """Mono float32 audio: a soft chord pad plus a click on every beat, louder on downbeats."""
    n = int(round(t.duration_s * sr))
    time = np.arange(n) / sr
    pad = 0.05 * sum(np.sin(2 * np.pi * f * time) for f in (220.0, 277.18, 329.63))
    # fade the pad in and out: an abrupt start or end reads as an onset, and a tracker puts a beat there
    fade = np.minimum(1.0, np.minimum(time, t.duration_s - time) / 0.4)
    pad *= np.clip(fade, 0.0, 1.0)
    click_len = int(0.03 * sr)
    env = np.exp(-np.arange(click_len) / (0.006 * sr))
    y = pad.astype(np.float64)
    for i, bt in enumerate(beat_times_s(t)):
        s = int(round(bt * sr))
        down = i % t.beats_per_bar == 0
        tone = (
            np.sin(2 * np.pi * (1760.0 if down else 880.0) * np.arange(click_len) / sr) * env * (0.9 if down else 0.5)
        )
        e = min(n, s + click_len)
        y[s:e] += tone[: e - s]
    return np.clip(y, -1, 1).astype(np.float32)


def click_track(
    duration_s: float = 12.0, bpm: float = 120.0, sr: int = SAMPLE_RATE_HZ, beats_per_bar: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """(samples (n,) float32, beat times (n_beats,) [s]) of a click track with a known beat (first beat at 0.5 s,
    accented downbeats)."""
    t = DemoTrack(
        track_id="click",
        dance_type="C",
        title="click",
        bpm=bpm,
        beats_per_bar=beats_per_bar,
        duration_s=duration_s,
        lead_in_s=0.5,
        caus=(),
        sequence=(),
    )
    return synth_audio(t, sr), beat_times_s(t)


def synth_markers(n_frames: int, bpm: float, fps: float = MOCAP_FPS, seed: int = 0) -> np.ndarray:
    """(3, 41, n_frames) marker positions [mm]: a standing figure that sways and steps on the beat."""
    rng = np.random.default_rng(seed)
    # Rough standing pose: height of each marker and a lateral/forward offset [mm].
    base = np.zeros((3, len(PLUG_IN_GAIT_41)))
    for j, name in enumerate(PLUG_IN_GAIT_41):
        side = -1.0 if name.startswith("L") else (1.0 if name.startswith("R") else 0.0)
        height = {
            "HD": 1650,
            "C7": 1450,
            "T10": 1250,
            "CLAV": 1420,
            "STRN": 1250,
            "RBAC": 1300,
            "SHO": 1420,
            "UPA": 1300,
            "ELB": 1150,
            "FRM": 1050,
            "WRA": 950,
            "WRB": 950,
            "FIN": 880,
            "WT": 1000,
            "THI": 750,
            "KNE": 500,
            "SHN": 300,
            "ANK": 80,
            "HEE": 50,
            "TOE": 40,
            "MT5": 40,
        }
        h = next(v for k, v in height.items() if name.endswith(k))
        width = (
            80
            if name.endswith(("HD", "WT"))
            else (180 if name.endswith(("SHO", "UPA", "ELB", "FRM", "WRA", "WRB", "FIN")) else 100)
        )
        base[:, j] = (side * width, 60.0 if name.startswith(("LF", "RF")) or name.endswith(("TOE", "MT5")) else 0.0, h)
    t = np.arange(n_frames) / fps
    phase = 2 * np.pi * bpm / 60.0 * t
    out = np.repeat(base[:, :, None], n_frames, axis=2)
    out[0] += (150 * np.sin(phase / 2))[None, :]  # sway across two beats
    out[1] += (300 * np.sin(phase / 4))[None, :]  # travel forward and back
    out[2] += (20 * np.abs(np.sin(phase / 2)))[None, :]  # rise and fall
    out += rng.normal(0, 0.5, out.shape)  # marker noise
    return out


def write_c3d(path: Path, markers_mm: np.ndarray, fps: float = MOCAP_FPS, subject: str = SUBJECT) -> None:
    """Write marker data (3, n_markers, n_frames) [mm] as a C3D file with subject-prefixed labels."""
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [fps]
    c["parameters"]["POINT"]["LABELS"]["value"] = [f"{subject}:{m}" for m in PLUG_IN_GAIT_41[: markers_mm.shape[1]]]
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, markers_mm.shape[1], markers_mm.shape[2]))
    pts[:3] = markers_mm
    c["data"]["points"] = pts
    c.write(str(path))


def build_demo(dst: Path) -> Dataset:
    """Write the demo dataset to ``dst`` (a new or empty directory)."""
    import soundfile as sf

    dst = Path(dst)
    if (dst / "dataset.json").exists() or (dst.exists() and any(dst.iterdir())):
        raise DatasetError(f"{dst}: exists and is not empty; the demo is written to a new directory")
    ds = Dataset.create(dst, message="demo dataset")
    tracks, beats, caus, files, clips, chors, steps = [], [], [], [], [], [], []
    now = utc_time()
    for k, t in enumerate(DEMO_TRACKS):
        buf = io.BytesIO()
        audio = synth_audio(t)
        sf.write(buf, audio, SAMPLE_RATE_HZ, format="WAV", subtype="PCM_16")
        rel, digest = ds.store_bytes(buf.getvalue(), "audio", ".wav")
        dur = len(audio) / SAMPLE_RATE_HZ
        tracks.append(
            Track(
                track_id=t.track_id,
                dance_type=t.dance_type,
                title=t.title,
                path=rel,
                sha256=digest,
                duration_s=dur,
                header_duration_s=dur,
                sample_rate_hz=SAMPLE_RATE_HZ,
                n_channels=1,
                release_dance_id=None,
            )
        )
        bt = beat_times_s(t)
        beats += [
            Beat(
                track_id=t.track_id,
                grid="corrected",
                beat_index=i,
                time_s=float(x),
                bar_index=i // t.beats_per_bar,
                beat_in_bar=i % t.beats_per_bar + 1,
            )
            for i, x in enumerate(bt)
        ]

        # One C3D file per dance type holding its clips back to back, as a capture session would.
        frames_per_beat = MOCAP_FPS * 60.0 / t.bpm
        total = int(round(sum(b for _, b in t.caus) * frames_per_beat)) + 1
        with tempfile.TemporaryDirectory() as tmp:
            p = Path(tmp) / "demo.c3d"
            write_c3d(p, synth_markers(total, t.bpm, seed=k))
            info = probe_c3d(p)
            c3d_rel, c3d_sha = ds.store_file(p, "c3d", ".c3d")
        c3d_id = f"demo-{t.dance_type}"
        files.append(
            C3dFile(
                c3d_id=c3d_id,
                sha256=c3d_sha,
                path=c3d_rel,
                frame_rate_hz=info.frame_rate_hz,
                n_frames=info.n_frames,
                first_frame=info.first_frame,
                n_markers=info.n_markers,
                units=info.units,
            )
        )
        start = 0.0
        for cau, nb in t.caus:
            end = start + nb * frames_per_beat
            clips.append(
                Clip(
                    clip_id=f"{cau}@{c3d_id}",
                    cau=cau,
                    c3d_id=c3d_id,
                    start_frame=start,
                    end_frame=end,
                    frame_rate_hz=MOCAP_FPS,
                    n_beats=nb,
                    release_row=None,
                    release_half_start_frame=None,
                    release_half_end_frame=None,
                )
            )
            fig, var = (int(x) for x in cau.split("-")[1:])
            caus.append(Cau(cau=cau, dance_type=t.dance_type, kind="motion", n_beats=nb, figure=fig, variant=var))
            start = end

        beats_of = dict(t.caus) | {"NIL": 1}
        specs = [StepSpec(c, beats_of[c]) for c in t.sequence]
        budget = sum(s.n_beats for s in specs)
        cid = f"DEMO_{t.dance_type}_1"
        chors.append(
            Choreography(
                choreography_id=cid,
                revision=1,
                name=cid,
                track_id=t.track_id,
                dance_type=t.dance_type,
                annotator="demo",
                status="approved",
                start_s=float(bt[0]),
                end_s=float(bt[0] + budget * 60.0 / t.bpm),
                grid_offset_beat=0,
                created_at=now,
                comment="built-in demo",
                release_order=None,
            )
        )
        steps += make_steps(cid, 1, specs)
    caus += [
        Cau(cau=n, dance_type=None, kind="special", n_beats=1 if n == "NIL" else None, figure=None, variant=None)
        for n in SPECIAL_TOKENS
    ]
    caus += [
        Cau(cau=n, dance_type=None, kind="no_motion", n_beats=None, figure=None, variant=None) for n in NO_MOTION_TOKENS
    ]
    with ds.transaction("demo dataset") as txn:
        for name, rows in (
            ("tracks", tracks),
            ("beats", beats),
            ("caus", caus),
            ("c3d_files", files),
            ("clips", clips),
            ("choreographies", chors),
            ("steps", steps),
        ):
            txn.write(name, frame_from_records(name, rows))
    return ds


def default_demo_path() -> Path:
    """Where ``choreo annotate`` keeps the demo dataset when none is given."""
    import os

    base = Path(os.environ.get("CHOREO_HOME", Path.home() / ".cache" / "choreo"))
    return base / "demo-dataset"


def ensure_demo(path: Path | None = None) -> Dataset:
    path = path or default_demo_path()
    if (path / "dataset.json").exists():
        return Dataset.open(path)
    return build_demo(path)


__all__ = [
    "build_demo",
    "ensure_demo",
    "default_demo_path",
    "DEMO_TRACKS",
    "beat_times_s",
    "synth_audio",
    "click_track",
    "write_c3d",
    "synth_markers",
]
