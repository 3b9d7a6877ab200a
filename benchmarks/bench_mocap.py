"""Motion capture on the real release: ingest, skeleton solve of every clip, kinematic beats, BVH export.

Targets: ingest all C3D files of raw_c3d/ (33 files, 51 MB) < 20 s; skeleton solve
of every clip < 30 s, with the forward-kinematics joint-centre error (mean, p95)
printed; BVH export of the longest clip < 1 s.
Run: python benchmarks/bench_mocap.py [SRC]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from choreo.dataset.mocap import skeleton as sk
from choreo.dataset.mocap.beats import BeatSettings
from choreo.dataset.mocap.clip_beats import detect_kinematic_beats
from choreo.dataset.mocap.clips import clip_frame_indices
from choreo.dataset.mocap.export import export_bvh
from choreo.dataset.mocap.ingest import add_c3d_files
from choreo.dataset.mocap.skeleton_store import load_skeleton, solve_skeletons
from choreo.dataset.recipes.choreonet import import_release
from choreo.dataset.store import Dataset

SRC = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1].parent / "shared" / "choreonet"


def verdict(seconds: float, target: float) -> str:
    return f"{seconds:.2f} s (target < {target:g} s: {'met' if seconds < target else 'MISSED'})"


def main() -> None:
    files = sorted((SRC / "raw_c3d").glob("*.c3d"))
    mb = sum(f.stat().st_size for f in files) / 1e6
    with tempfile.TemporaryDirectory() as tmp:
        fresh = Dataset.create(Path(tmp) / "fresh")
        t = time.perf_counter()
        res = add_c3d_files(fresh, files)
        ingest = time.perf_counter() - t
        frames = sum(r.n_frames for r in res)
        print(
            f"ingest {len(res)} C3D files ({mb:.1f} MB, {frames} frames, {sum(r.markers_with_gaps for r in res)} "
            f"markers with gaps): {verdict(ingest, 20)}"
        )

        ds_path = Path(tmp) / "release"
        import_release(SRC, ds_path, decode_audio=False)
        ds = Dataset.open(ds_path)
        add_c3d_files(ds, files)
        clips = ds.read("clips")
        stored = set(ds.read("c3d_files").dropna(subset=["sha256"])["c3d_id"])
        usable = clips[clips["c3d_id"].isin(stored)]
        t = time.perf_counter()
        solved = solve_skeletons(ds)
        solve = time.perf_counter() - t
        n_solved = sum(r.n_frames for r in solved)
        err_all = np.concatenate([r.fk_errors_mm for r in solved])
        print(
            f"skeleton solve of every clip: {len(usable)} clips with a stored file (of {len(clips)}) in {len(solved)} "
            "files, "
            f"{n_solved} frames (whole files, gap-filled, stored): {verdict(solve, 30)}"
        )
        print(
            f"  FK joint-centre error, all solved frames and joints: mean {err_all.mean():.1f} mm, p95 "
            f"{np.percentile(err_all, 95):.1f} mm (n={err_all.size})"
        )
        per_clip = []
        cache = {c: load_skeleton(ds, c) for c in sorted(set(usable["c3d_id"]))}
        for c in usable.itertuples():
            m = cache[c.c3d_id]
            a, b = clip_frame_indices(c.start_frame, c.end_frame, m.n_frames)
            per_clip.append(sk.fk_error_mm(m.slice(a, b)))
        e = np.concatenate(per_clip)
        print(
            f"  FK joint-centre error over clip frames only: mean {e.mean():.1f} mm, p95 {np.percentile(e, 95):.1f} mm"
        )
        t = time.perf_counter()
        rest = solve_skeletons(ds, sorted(stored))
        print(
            f"skeleton solve of the other {sum(r.status == 'solved' for r in rest)} stored files (no clip uses them): "
            f"{time.perf_counter() - t:.2f} s"
        )
        unsolved = [u for r in rest for u in r.unsolved if "not solved" in u]
        print(f"  not solved: {unsolved}")

        t = time.perf_counter()
        kb, skipped = detect_kinematic_beats(ds, settings=BeatSettings())
        beats_s = time.perf_counter() - t
        with_nb = [r for r in kb if r.n_beats]
        ratio = sum(r.n_kinematic_beats for r in with_nb) / sum(r.n_beats for r in with_nb)
        hit = np.mean([r.beat_hit_share for r in with_nb])
        print(
            f"kinematic beats of {len(kb)} clips in {beats_s:.2f} s ({BeatSettings().signature()}): "
            f"{ratio:.2f} kinematic beats per musical beat, {hit:.0%} of musical beats within "
            f"{BeatSettings().tolerance_s:g} s of one; skipped {len(skipped)}"
        )

        longest = usable.assign(n=usable["end_frame"] - usable["start_frame"]).sort_values("n").iloc[-1]
        out = Path(tmp) / "longest.bvh"
        t = time.perf_counter()
        n, _ = export_bvh(ds, longest["clip_id"], out)
        bvh = time.perf_counter() - t
        print(
            f"BVH export of the longest clip {longest['clip_id']} ({n} frames, {out.stat().st_size / 1e6:.1f} MB): "
            f"{verdict(bvh, 1)}"
        )


if __name__ == "__main__":
    main()
