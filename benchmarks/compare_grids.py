"""The detected beat grids of every track, old pipeline against new: identical, within a frame, or how far apart.

*old* is madmom's front end shared between the RNNs with madmom's ensembles
(``extract_reference``), *new* the float32 front end with the stateless ensembles
(``extract``); both track beats and bars with the settings ``choreo features`` uses
(the tempo range of each dance type from the annotations). Per track: the number of
beats of each, the largest difference between matching beats in frames (100 fps), the
bar positions, and the activations' largest difference. Exit code 1 when a grid
differs by more than one frame or in its number of beats.
Run: python benchmarks/compare_grids.py [DATASET] [--workers 2] [--tracks N]
(DATASET: default a fresh import of ../shared/choreonet)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from choreo.dataset.recipes.choreonet import import_release
from choreo.dataset.store import Dataset

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_features import SRC, load_average, run_tracks, track_settings  # noqa: E402  (the same runs as the benchmark)

FPS = 100


def compare(old, new) -> dict:
    """One track's grids and activations compared."""
    same_n = len(old.beat_times_s) == len(new.beat_times_s)
    diff_frames = (
        float(np.abs(old.beat_times_s - new.beat_times_s).max() * FPS) if same_n and len(old.beat_times_s) else None
    )
    return {
        "track": old.track_id,
        "beats": (len(old.beat_times_s), len(new.beat_times_s)),
        "identical": same_n and np.array_equal(old.beat_times_s, new.beat_times_s),
        "max_frames": diff_frames,
        "bars_same": same_n and np.array_equal(old.beat_in_bar, new.beat_in_bar),
        "act_diff": max(float(np.abs(old.activations[k] - new.activations[k]).max()) for k in old.activations),
    }


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", nargs="?", help="a dataset folder (default: a fresh import of the release)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tracks", type=int, default=0, help="only the first N tracks (0: all)")
    a = ap.parse_args()
    print(f"load average before: {load_average()}")
    with tempfile.TemporaryDirectory() as tmp:
        ds = Dataset.open(Path(a.dataset) if a.dataset else import_release(SRC, Path(tmp) / "ds").dataset)
        tracks = ds.read("tracks")
        ids = [
            t
            for t, sha, p in zip(tracks["track_id"], tracks["sha256"], tracks["path"])
            if isinstance(sha, str) and ds.resolve(p).exists()
        ]
        jobs = track_settings(ds, ids[: a.tracks or None])
        old, old_s = run_tracks(jobs, "before", a.workers)
        new, new_s = run_tracks(jobs, "after", a.workers)
    by_new = {r.track_id: r for r in new}
    rows = sorted((compare(o, by_new[o.track_id]) for o in old), key=lambda r: r["track"])
    identical = sum(r["identical"] for r in rows)
    within = sum(r["max_frames"] is not None and r["max_frames"] <= 1.0 + 1e-9 for r in rows)
    worst = max((r["max_frames"] for r in rows if r["max_frames"] is not None), default=0.0)
    audio = sum(r.duration_s for r in old)
    for r in rows:
        if not r["identical"]:
            print(
                f"  {r['track']:8} beats {r['beats'][0]} -> {r['beats'][1]}, max difference "
                f"{'n/a' if r['max_frames'] is None else format(r['max_frames'], '.2f')} frames, bar positions "
                f"{'same' if r['bars_same'] else 'DIFFERENT'}"
            )
    print(
        f"{len(rows)} tracks ({audio / 60:.1f} min): {identical} identical grids, {within} within one frame "
        f"(same number of beats, every beat within 10 ms), {len(rows) - within} beyond; largest beat difference "
        f"{worst:.2f} frames; bar positions identical in {sum(r['bars_same'] for r in rows)}; activations differ "
        f"by at most {max(r['act_diff'] for r in rows):.1e}"
    )
    print(f"old {old_s:.1f} s, new {new_s:.1f} s on {a.workers} processes; load average after: {load_average()}")
    return 0 if within == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
