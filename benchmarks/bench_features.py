"""Features of the whole real release: shared pipeline vs the naive one, then a cached re-run.

Targets: the release (47 tracks) in < 4 minutes on 2 cores; >= 1.3x faster than the
naive pipeline (each madmom processor on its own, decoding the file itself, as in
madmom's examples) with the same number of processes; a cached re-run in < 5 s;
< 2 GB peak memory per worker.
Run: python benchmarks/bench_features.py [--workers 2] [--tracks N] [--skip-naive]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from choreo.dataset.recipes.choreonet import import_release
from choreo.dataset.store import Dataset

SRC = Path(__file__).resolve().parents[1].parent / "shared" / "choreonet"


def naive_track(path: str) -> tuple[float, float, dict[str, float], float]:
    """One track the naive way; returns (audio s, wall s, per-step s, peak RSS MB)."""
    import soundfile as sf
    from madmom.audio.chroma import DeepChromaProcessor
    from madmom.audio.signal import Signal
    from madmom.features.beats import DBNBeatTrackingProcessor, RNNBeatProcessor
    from madmom.features.downbeats import DBNDownBeatTrackingProcessor, RNNDownBeatProcessor
    from madmom.features.onsets import RNNOnsetProcessor

    from choreo.dataset.music.extract import quiet_onnxruntime, to_mono_44k

    quiet_onnxruntime()
    t0 = time.perf_counter()
    steps: dict[str, float] = {}
    out = {}
    for name, make in (
        ("beat", RNNBeatProcessor),
        ("onset", RNNOnsetProcessor),
        ("downbeat", RNNDownBeatProcessor),
        ("chroma", DeepChromaProcessor),
    ):
        t = time.perf_counter()
        x, sr = sf.read(path, dtype="float32", always_2d=True)  # each processor loads the file itself
        out[name] = make()(Signal(to_mono_44k(x, sr), sample_rate=44100, num_channels=1))
        steps[name] = time.perf_counter() - t
    t = time.perf_counter()
    DBNBeatTrackingProcessor(fps=100)(out["beat"])
    DBNDownBeatTrackingProcessor(beats_per_bar=[3, 4], fps=100)(out["downbeat"])
    steps["dbn"] = time.perf_counter() - t
    return len(x) / sr, time.perf_counter() - t0, steps, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tracks", type=int, default=0, help="only the first N tracks (0: all)")
    ap.add_argument("--skip-naive", action="store_true")
    a = ap.parse_args()
    from choreo.dataset.music.pipeline import run_features

    with tempfile.TemporaryDirectory() as tmp:
        ds = Dataset.open(import_release(SRC, Path(tmp) / "ds").dataset)
        tracks = ds.read("tracks")
        present = tracks[tracks["sha256"].notna()]
        ids = list(present["track_id"])[: a.tracks or None]
        paths = [str(ds.resolve(p)) for p in present[present["track_id"].isin(ids)]["path"]]

        t = time.perf_counter()
        s = run_features(ds, ids, workers=a.workers)
        shared = time.perf_counter() - t
        audio = sum(r.duration_s for r in s.results)
        print(
            f"shared pipeline: {len(s.results)} tracks, {audio / 60:.1f} min of audio in {shared:.1f} s on "
            f"{a.workers} processes "
            f"({audio / shared:.1f}x realtime; target < 240 s: {'met' if shared < 240 else 'MISSED'}); failed: "
            f"{[r.track_id for r in s.failed]}"
        )
        steps: dict[str, float] = {}
        for r in s.results:
            for k, v in r.timings_s.items():
                steps[k] = steps.get(k, 0.0) + v
        print(
            "  realtime factor per step (audio s / compute s, one process): "
            + ", ".join(f"{k} {audio / v:.0f}x" for k, v in steps.items())
        )
        print(
            f"  peak memory per worker: {max(r.max_rss_mb for r in s.results):.0f} MB (target < 2048 MB); longest "
            f"track {max(r.duration_s for r in s.results):.0f} s"
        )

        t = time.perf_counter()
        again = run_features(ds, ids, workers=a.workers)
        cached = time.perf_counter() - t
        print(
            f"cached re-run: {cached:.2f} s, {len(again.results)} computed, {len(again.cached)} cached (target < 5 s: "
            f"{'met' if cached < 5 else 'MISSED'})"
        )

        if not a.skip_naive:
            t = time.perf_counter()
            with ProcessPoolExecutor(max_workers=a.workers, mp_context=mp.get_context("spawn")) as pool:
                res = list(pool.map(naive_track, sorted(paths, key=lambda p: -Path(p).stat().st_size)))
            naive = time.perf_counter() - t
            nsteps: dict[str, float] = {}
            for _, _, st, _ in res:
                for k, v in st.items():
                    nsteps[k] = nsteps.get(k, 0.0) + v
            print(
                f"naive pipeline: {naive:.1f} s on {a.workers} processes ({audio / naive:.1f}x realtime), peak "
                f"{max(r[3] for r in res):.0f} MB per worker"
            )
            print(
                "  per processor (audio s / compute s): "
                + ", ".join(f"{k} {audio / v:.0f}x" for k, v in nsteps.items())
            )
            print(
                f"speed-up of the shared pipeline: {naive / shared:.2f}x (target >= 1.3x: "
                f"{'met' if naive / shared >= 1.3 else 'MISSED'})"
            )


if __name__ == "__main__":
    main()
