"""Features of the real release, before and after the float32 front end, in one run: the time per step and the ratio.

*before* is the pipeline as it was: madmom's STFT and spectrogram classes shared between the
three RNNs, madmom's ensembles on one thread (``extract_reference``), per track decode, extract
and the two DBN trackers, on ``--workers`` processes. *after* is ``run_features`` itself (the
float32 front end, the ensembles' members on the worker's share of the cores, each track
committed), on the same tracks and processes. Then a cached re-run, and with ``--naive`` each
madmom processor on its own (the pipeline's first baseline).

Targets (issue 37): the release (47 tracks) in <= 90 s on 2 cores (>= 100x realtime), the front
end >= 200x realtime per process; the cached re-run < 5 s; < 2 GB peak memory per worker.
With ``--upload``: instead, the upload of a 4-minute song (the release's C-6, 238 s of MP3) to a
fresh demo dataset until its features and grid are committed, as the annotator does it, before
(the old pipeline on one thread, in the page's run) and after (the background queue, networks
loaded at the server's start), each ``--repeat`` times (target < 4 s on a quiet machine).
With ``--front-end``: only the networks' front end, madmom's against the float32 one, in this one
process on the first ``--tracks`` tracks (default 6), in CPU and wall seconds.
Run: python benchmarks/bench_features.py [--workers 2] [--tracks N] [--naive] [--upload [--repeat 3]]
[--front-end]
Timings depend on what else the machine runs: the load average is printed before and after.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import resource
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from choreo.dataset.music.extract import TrackingSettings
from choreo.dataset.recipes.choreonet import import_release
from choreo.dataset.store import Dataset

SRC = Path(__file__).resolve().parents[1].parent / "shared" / "choreonet"
STEPS = (
    "decode",
    "resample",
    "front_end",
    "beat_rnn",
    "onset_rnn",
    "downbeat_rnn",
    "chroma",
    "beat_dbn",
    "downbeat_dbn",
)


def cpu_s() -> float:
    """CPU seconds of this process and its finished children (a pool's workers, once it is shut down)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def load_average() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3]) if Path("/proc/loadavg").exists() else "n/a"


@dataclass(frozen=True)
class TrackRun:
    track_id: str
    duration_s: float
    wall_s: float
    cpu_s: float  # CPU seconds of the process, all its threads: less swayed by other work on the machine than wall_s
    steps_s: dict[str, float]
    beat_times_s: np.ndarray
    beat_in_bar: np.ndarray
    max_rss_mb: float
    activations: dict[str, np.ndarray]  # beat, onset, downbeat (n_frames[, 2]) at 100 fps


def track_settings(ds: Dataset, track_ids: list[str]) -> list[tuple[str, str, TrackingSettings]]:
    """(track id, audio path, tracker settings) as ``run_features`` chooses them."""
    from choreo.dataset.music.pipeline import beats_per_bar_by_type, tempo_ranges

    ranges = tempo_ranges(ds)
    bpb = beats_per_bar_by_type(ds.manifest().dance_types)
    tracks = ds.read("tracks").set_index("track_id")
    out = []
    for t in track_ids:
        r = tracks.loc[t]
        rng = ranges[r["dance_type"]]
        out.append((t, str(ds.resolve(r["path"])), TrackingSettings(rng.min_bpm, rng.max_bpm, bpb[r["dance_type"]])))
    return out


def run_track(job: tuple[str, str, TrackingSettings, str, int]) -> TrackRun:
    """One track, decode to bar positions, by the ``before`` (madmom's front end) or ``after`` path."""
    from choreo.dataset.media import decode_audio
    from choreo.dataset.music.extract import extract, extract_reference, track_beats

    track_id, path, settings, which, threads = job
    t0, c0 = time.perf_counter(), time.process_time()
    samples, rate = decode_audio(Path(path), [])
    steps = {"decode": time.perf_counter() - t0}
    act = (extract if which == "after" else extract_reference)(samples, rate, threads=threads)
    del samples
    tr = track_beats(act, settings)
    steps |= act.timings_s | tr.timings_s
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    acts = {"beat": act.beat, "onset": act.onset, "downbeat": act.downbeat}
    return TrackRun(
        track_id,
        act.duration_s,
        time.perf_counter() - t0,
        time.process_time() - c0,
        steps,
        tr.beat_times_s,
        tr.beat_in_bar,
        rss,
        acts,
    )


def run_tracks(jobs: list[tuple[str, str, TrackingSettings]], which: str, workers: int) -> tuple[list[TrackRun], float]:
    """Every track by one path on ``workers`` spawned processes, longest first (as the pipeline orders them)."""
    from choreo.dataset.music.networks import threads_for

    threads = threads_for(workers) if which == "after" else 1  # before: the old pipeline's one thread
    order = sorted(jobs, key=lambda j: -Path(j[1]).stat().st_size)
    t = time.perf_counter()
    if workers <= 1:
        runs = [run_track((*j, which, threads)) for j in order]
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
            runs = list(pool.map(run_track, [(*j, which, threads) for j in order]))
    return runs, time.perf_counter() - t


def step_table(audio_s: float, before: dict[str, float], after: dict[str, float]) -> str:
    """Realtime factor per step (audio seconds per compute second, one process) before and after, and the ratio."""
    lines = [f"  {'step':14} {'before':>9} {'after':>9} {'speed-up':>9}"]
    for k in (*STEPS, "total"):
        b = sum(before.values()) if k == "total" else before.get(k, 0.0)
        a = sum(after.values()) if k == "total" else after.get(k, 0.0)
        if not b and not a:
            continue
        lines.append(
            f"  {k:14} {audio_s / b if b else float('nan'):8.0f}x {audio_s / a if a else float('nan'):8.0f}x "
            f"{b / a if a else float('nan'):8.2f}x"
        )
    return "\n".join(lines)


def summed(step_dicts) -> dict[str, float]:
    out: dict[str, float] = {}
    for d in step_dicts:
        for k, v in d.items():
            out[k] = out.get(k, 0.0) + v
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tracks", type=int, default=0, help="only the first N tracks (0: all)")
    ap.add_argument("--naive", action="store_true", help="also each madmom processor on its own (slow)")
    ap.add_argument("--upload", action="store_true", help="only the upload of one 4-minute song")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--front-end", action="store_true", help="only the front end, one process")
    a = ap.parse_args()
    if a.upload:
        upload(a.repeat)
        return
    if a.front_end:
        front_end(a.tracks or 6)
        return
    from choreo.dataset.music.pipeline import run_features

    print(f"load average before: {load_average()}; {os.cpu_count()} CPUs; {a.workers} processes")
    with tempfile.TemporaryDirectory() as tmp:
        ds = Dataset.open(import_release(SRC, Path(tmp) / "ds").dataset)
        tracks = ds.read("tracks")
        present = tracks[tracks["sha256"].notna()]
        ids = list(present["track_id"])[: a.tracks or None]
        jobs = track_settings(ds, ids)

        c = cpu_s()
        before, before_s = run_tracks(jobs, "before", a.workers)
        before_cpu = cpu_s() - c
        audio = sum(r.duration_s for r in before)

        t, c = time.perf_counter(), cpu_s()
        s = run_features(ds, ids, workers=a.workers)
        after_s, after_cpu = time.perf_counter() - t, cpu_s() - c
        if s.failed:
            print(f"FAILED: {[(r.track_id, r.error) for r in s.failed]}")
        after_steps = summed(r.timings_s for r in s.results)
        print(
            f"{len(s.results)} tracks, {audio / 60:.1f} min of audio, on {a.workers} processes:\n"
            f"  before: {before_s:6.1f} s ({audio / before_s:5.1f}x realtime), peak "
            f"{max(r.max_rss_mb for r in before):.0f} MB per worker\n"
            f"  after:  {after_s:6.1f} s ({audio / after_s:5.1f}x realtime), peak "
            f"{max(r.max_rss_mb for r in s.results):.0f} MB per worker (target < 2048 MB), each track committed\n"
            f"  speed-up {before_s / after_s:.2f}x; target <= 90 s for the release's 47 tracks (>= 100x realtime): "
            f"{'met' if audio / after_s >= 100 else 'MISSED'}"
        )
        print(
            f"  CPU time, all processes (less swayed by other work than wall time): before {before_cpu:.1f} s, after "
            f"{after_cpu:.1f} s, {before_cpu / after_cpu:.2f}x; audio s per CPU s: before {audio / before_cpu:.1f}x, "
            f"after {audio / after_cpu:.1f}x (on {a.workers} idle cores at best {a.workers * audio / after_cpu:.0f}x "
            "realtime)"
        )
        print("realtime factor per step (audio s / wall s, one process):")
        print(step_table(audio, summed(r.steps_s for r in before), after_steps))
        fe = audio / after_steps["front_end"]
        print(f"  front end after: {fe:.0f}x realtime per process (target >= 200x: {'met' if fe >= 200 else 'MISSED'})")

        t = time.perf_counter()
        again = run_features(ds, ids, workers=a.workers)
        cached = time.perf_counter() - t
        print(
            f"cached re-run: {cached:.2f} s, {len(again.results)} computed, {len(again.cached)} cached (target < 5 s: "
            f"{'met' if cached < 5 else 'MISSED'})"
        )
        if a.naive:
            naive, naive_s = run_naive([j[1] for j in jobs], a.workers)
            print(
                f"naive pipeline (each madmom processor on its own): {naive_s:.1f} s ({audio / naive_s:.1f}x "
                f"realtime); after is {naive_s / after_s:.2f}x faster"
            )
    print(f"load average after: {load_average()}")


def front_end(n_tracks: int) -> None:
    """The networks' inputs of the first ``n_tracks`` tracks, madmom's classes against the float32 pass."""
    from threadpoolctl import threadpool_limits

    from choreo.dataset.media import decode_audio
    from choreo.dataset.music.extract import to_mono_44k
    from choreo.dataset.music.frontend import chroma_input, network_inputs, network_inputs_madmom

    print(f"load average before: {load_average()}")
    paths = sorted((SRC / "music").rglob("*.mp3"))[:n_tracks]
    spent = {k: [0.0, 0.0] for k in ("madmom", "float32", "float32, chroma's too")}
    audio = 0.0
    with threadpool_limits(limits=1, user_api="blas"):
        for p in paths:
            x = to_mono_44k(*decode_audio(p, []))
            audio += len(x) / 44100
            for k, f in (
                ("madmom", network_inputs_madmom),
                ("float32", network_inputs),
                ("float32, chroma's too", lambda x: (network_inputs(x), chroma_input(x))),
            ):
                t, c = time.perf_counter(), time.process_time()
                f(x)
                spent[k][0] += time.perf_counter() - t
                spent[k][1] += time.process_time() - c
    for k, (wall, cpu) in spent.items():
        print(
            f"  {k:22} {audio / wall:6.0f}x realtime by wall time, {audio / cpu:6.0f}x by CPU time "
            f"({len(paths)} tracks, {audio / 60:.1f} min)"
        )
    fe = audio / spent["float32"][1]
    print(
        f"  speed-up {spent['madmom'][1] / spent['float32'][1]:.2f}x (CPU); target >= 200x per process: "
        f"{'met' if fe >= 200 else 'MISSED'} by CPU time; load average after: {load_average()}"
    )


UPLOAD_SONG = SRC / "music" / "C" / "6.mp3"


def upload(repeat: int) -> None:
    """Seconds from the upload's bytes to its committed features and grid, before and after (see the docstring)."""
    import choreo.dataset.music.pipeline as pipeline
    from choreo.annotator.uploads import add_track_upload
    from choreo.dataset.demo import build_demo
    from choreo.dataset.music.background import FeatureQueue
    from choreo.dataset.music.extract import extract, extract_reference

    def old_extract(samples, rate, threads=1, on_step=None):  # what the page's run computed before: one thread
        return extract_reference(samples, rate)

    data = UPLOAD_SONG.read_bytes()
    print(f"load average before: {load_average()}; {os.cpu_count()} CPUs; upload of {UPLOAD_SONG.name}")
    extract_reference(np.zeros(44100, np.float32), 44100)  # madmom's networks loaded, as a server had them
    FeatureQueue.warm_up().join()
    times: dict[str, list[float]] = {"before": [], "after": []}
    for i in range(repeat):
        for which in ("before", "after"):
            with tempfile.TemporaryDirectory() as tmp:
                ds = build_demo(Path(tmp) / "ds")
                t = time.perf_counter()
                tr = add_track_upload(ds, UPLOAD_SONG.name, data, "C")
                if which == "after":
                    q = FeatureQueue(ds)
                    q.submit([tr.track_id])
                    q.wait()
                    p = q.current()
                    ok = p is not None and p.state == "done"
                else:  # the page's own run, with the old extraction in the pipeline's place
                    pipeline.extract = old_extract
                    try:
                        ok = not pipeline.run_features(ds, [tr.track_id], workers=1).failed
                    finally:
                        pipeline.extract = extract
                if not ok:
                    raise SystemExit(f"{which}: the upload's features failed")
                times[which].append(time.perf_counter() - t)
                print(f"  {which} #{i + 1}: {times[which][-1]:.2f} s (load average {load_average()})")
    b, a = min(times["before"]), min(times["after"])
    print(
        f"upload of a {tr.duration_s:.0f} s song to its features and grid committed: before {b:.2f} s, after "
        f"{a:.2f} s (best of {repeat}), {b / a:.2f}x; target < 4 s on a quiet machine: {'met' if a < 4 else 'MISSED'}"
    )
    print(f"load average after: {load_average()}")


def naive_track(path: str) -> float:
    """One track the naive way (each processor decodes the file itself); returns its audio seconds."""
    import soundfile as sf
    from madmom.audio.chroma import DeepChromaProcessor
    from madmom.audio.signal import Signal
    from madmom.features.beats import DBNBeatTrackingProcessor, RNNBeatProcessor
    from madmom.features.downbeats import DBNDownBeatTrackingProcessor, RNNDownBeatProcessor
    from madmom.features.onsets import RNNOnsetProcessor

    from choreo.dataset.music.extract import quiet_onnxruntime, to_mono_44k

    quiet_onnxruntime()
    out = {}
    for name, make in (
        ("beat", RNNBeatProcessor),
        ("onset", RNNOnsetProcessor),
        ("downbeat", RNNDownBeatProcessor),
        ("chroma", DeepChromaProcessor),
    ):
        x, sr = sf.read(path, dtype="float32", always_2d=True)
        out[name] = make()(Signal(to_mono_44k(x, sr), sample_rate=44100, num_channels=1))
    DBNBeatTrackingProcessor(fps=100)(out["beat"])
    DBNDownBeatTrackingProcessor(beats_per_bar=[3, 4], fps=100)(out["downbeat"])
    return len(x) / sr


def run_naive(paths: list[str], workers: int) -> tuple[float, float]:
    t = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        audio = sum(pool.map(naive_track, sorted(paths, key=lambda p: -Path(p).stat().st_size)))
    return audio, time.perf_counter() - t


if __name__ == "__main__":
    main()
