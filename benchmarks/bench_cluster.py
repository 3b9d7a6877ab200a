"""Features on a Dask cluster: scaling from 1 to 2 workers, the engine's overhead, the single writer's commits.

On the same real tracks, each run on a fresh copy of one dataset (nothing cached):

* local processes, ``run_features(workers=1)`` and ``workers=2`` (today's path);
* Dask's local cluster, ``local:1`` and ``local:2`` (``--cluster local:N``);

printing each run's wall time and throughput, the 2-to-1 worker ratio (goal >= 1.8x on
2 free cores) and the engine's overhead per track against local processes with the same
number of workers (goal < 5 %). The cluster's start is timed apart: it is paid once per job.

Then the one writer: every result a worker sends back is committed by this process, one
transaction per track (feature files, the ``features`` and ``beats`` tables, the manifest).
A commit rewrites the tables, so its cost grows with the dataset; it is measured on datasets
already holding the features and grids of N tracks, and the script projects 10,000 tracks
on 50 workers from the measured per-track cost and commit rate.

With ``--commit-batch B`` the writer commits B tracks per transaction; the same sizes are timed that way.

Run: python benchmarks/bench_cluster.py [--tracks 8] [--commit-sizes 0,1000,3000,10000] [--commits 15] [--commit-batch
50]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from choreo.dataset.cluster import Cluster
from choreo.dataset.music.pipeline import Job, JobResult, commit_result, commit_results, run_features
from choreo.dataset.store import Dataset
from choreo.dataset.tracks import add_track

SRC = Path(__file__).resolve().parents[1].parent / "shared" / "choreonet"


def real_tracks(n: int) -> list[tuple[str, Path]]:
    """``n`` tracks of the release, spread over the dance types and lengths (every k-th by size)."""
    files = sorted(SRC.glob("music/*/*.mp3"), key=lambda p: p.stat().st_size)
    step = max(1, len(files) // n)
    return [(p.parent.name, p) for p in files[::step][:n]]


def one_run(template: Path, work: Path, name: str, **kw) -> tuple[float, list[JobResult]]:
    root = work / name
    shutil.copytree(template, root)
    t = time.perf_counter()
    s = run_features(Dataset.open(root), **kw)
    wall = time.perf_counter() - t
    if s.failed:
        raise SystemExit(f"{name}: {[(r.track_id, r.error) for r in s.failed]}")
    shutil.rmtree(root)
    return wall, s.results


def filled_dataset(work: Path, template_result: tuple[Job, JobResult], n_tracks: int) -> Dataset:
    """A dataset whose features and beats tables hold rows for ``n_tracks`` tracks like the sample one."""
    job, res = template_result
    ds = Dataset.create(work / f"filled-{n_tracks}")
    if n_tracks:
        one = Dataset.create(work / f"one-{n_tracks}")
        commit_result(one, job, res)
        feats, beats = one.read("features"), one.read("beats")
        feats = pd.concat([feats.assign(audio_sha256=_sha(i)) for i in range(n_tracks)], ignore_index=True)
        beats = pd.concat([beats.assign(track_id=f"F-{i}") for i in range(n_tracks)], ignore_index=True)
        with ds.transaction("filled") as txn:
            txn.write("features", feats)
            txn.write("beats", beats)
    return ds


def _sha(i: int) -> str:
    return hashlib.sha256(f"bench-{i}".encode()).hexdigest()


def commit_rate(ds: Dataset, job: Job, res: JobResult, commits: int) -> float:
    """Commits per second of one writer adding new tracks' results to ``ds``."""
    t = time.perf_counter()
    for i in range(commits):
        commit_result(ds, replace(job, track_id=f"N-{i}", audio_sha256=_sha(10**9 + i)), res)
    return commits / (time.perf_counter() - t)


def batched_rate(ds: Dataset, job: Job, res: JobResult, batch: int, commits: int) -> float:
    """Tracks per second of one writer committing ``batch`` new tracks per transaction (``--commit-batch``)."""
    t = time.perf_counter()
    for c in range(commits):
        commit_results(
            ds,
            [
                (replace(job, track_id=f"B-{c}-{i}", audio_sha256=_sha(2 * 10**9 + c * batch + i)), res)
                for i in range(batch)
            ],
        )
    return commits * batch / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tracks", type=int, default=8)
    ap.add_argument(
        "--commit-sizes", default="0,1000,3000,10000", help="dataset sizes [tracks] at which commits are timed"
    )
    ap.add_argument("--commits", type=int, default=15, help="commits timed per size")
    ap.add_argument(
        "--commit-batch",
        type=int,
        default=50,
        help="tracks per commit for the batched writer (choreo features --commit-batch)",
    )
    ap.add_argument(
        "--writer-only",
        action="store_true",
        help="only the single writer: one local run for sample results, then the commit timings",
    )
    a = ap.parse_args()
    if len({int(x) for x in a.commit_sizes.split(",")}) < 2:  # the projection fits commit time to dataset size
        ap.error("--commit-sizes needs two sizes or more (e.g. 0,1000)")
    print(
        f"machine: {os.cpu_count()} cores, load average {', '.join(f'{x:.1f}' for x in os.getloadavg())} at the start"
    )
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        template = work / "template"
        ds = Dataset.create(template)
        tracks = real_tracks(a.tracks)
        for dance_type, p in tracks:
            add_track(ds, p, dance_type)
        audio_s = float(ds.read("tracks")["duration_s"].sum())
        print(f"{len(tracks)} real tracks, {audio_s:.0f} s of audio ({', '.join(f'{t}/{p.name}' for t, p in tracks)})")

        walls: dict[str, float] = {}
        computed: dict[str, list[JobResult]] = {}
        walls["local 1"], computed["local 1"] = one_run(template, work, "l1", workers=1)
        if a.writer_only:
            n = len(tracks)
            return writer(a, work, template, computed["local 1"], walls["local 1"] / n, audio_s / n)
        walls["local 2"], computed["local 2"] = one_run(template, work, "l2", workers=2)
        starts = {}
        for n in (1, 2):
            t = time.perf_counter()
            with Cluster(f"local:{n}") as cluster:
                starts[n] = time.perf_counter() - t
                walls[f"cluster {n}"], computed[f"cluster {n}"] = one_run(template, work, f"c{n}", cluster=cluster)
        results = computed["cluster 1"]
        n = len(tracks)
        print(
            "\n| run | wall [s] | tracks/min | audio s per s | wall per track [s] | compute per track inside the "
            "worker [s] |"
        )
        print("|---|---|---|---|---|---|")
        for k, w in walls.items():
            inside = sum(r.wall_s for r in computed[k]) / n
            print(f"| {k} | {w:.1f} | {60 * n / w:.2f} | {audio_s / w:.1f} | {w / n:.2f} | {inside:.2f} |")
        print(
            f"\nlocal cluster start: {starts[1]:.1f} s (1 worker), {starts[2]:.1f} s (2 workers), once per job, not "
            "in the walls above"
        )
        print(
            f"throughput 2 vs 1 workers: cluster {walls['cluster 1'] / walls['cluster 2']:.2f}x, "
            f"local processes {walls['local 1'] / walls['local 2']:.2f}x (goal >= 1.8x)"
        )
        # On a shared machine the load drifts between runs; with one worker, wall minus the compute inside
        # the task is what the engine adds (dispatch, transfer, and the commit here), whatever the load.
        outside = {k: (walls[f"{k} 1"] - sum(r.wall_s for r in computed[f"{k} 1"])) / n for k in ("local", "cluster")}
        print(
            f"outside the task, 1 worker: local {outside['local'] * 1000:.0f} ms per track, cluster "
            f"{outside['cluster'] * 1000:.0f} ms per track "
            f"(engine: {(outside['cluster'] - outside['local']) * 1000:+.0f} ms, "
            f"{100 * (outside['cluster'] - outside['local']) / (walls['local 1'] / n):+.1f} % of a local track)"
        )
        for w in (1, 2):
            d = walls[f"cluster {w}"] - walls[f"local {w}"]
            print(
                f"engine overhead, {w} worker(s): {d / n * 1000:+.0f} ms per track, "
                f"{100 * d / walls[f'local {w}']:+.1f} % of the local wall (goal < 5 %)"
            )

        writer(a, work, template, results, walls["cluster 1"] / n, audio_s / n)


def writer(a, work: Path, template: Path, results: list[JobResult], per_track_s: float, mean_audio_s: float) -> None:
    """The single writer on datasets of growing size, and the projection for 10,000 tracks on 50 workers."""
    sample = max(results, key=lambda r: r.duration_s)
    job = _job_for(template, sample)
    sizes = sorted({int(x) for x in a.commit_sizes.split(",")})
    rates = {}
    print(
        f"\nsingle writer: commits of one track's results ({sample.duration_s:.0f} s of audio, "
        f"{len(sample.tracked.beat_times_s)} beats), "
        f"{a.commits} per dataset size"
    )
    B = a.commit_batch
    batched = {}
    print(f"| tracks in the dataset | commits/s | ms per commit | tracks/s, {B} per commit |")
    print("|---|---|---|---|")
    for size in sizes:
        filled = filled_dataset(work, (job, sample), size)
        rates[size] = commit_rate(filled, job, sample, a.commits)
        batched[size] = batched_rate(filled, job, sample, B, max(2, a.commits // 5))
        print(f"| {size} | {rates[size]:.1f} | {1000 / rates[size]:.0f} | {batched[size]:.1f} |")
        shutil.rmtree(filled.root)

    # paper projection: 10,000 tracks on 50 workers
    n_total, workers = 10_000, 50
    compute_s = n_total * per_track_s / workers
    xs = np.array(sizes, float)
    ms = np.array([1000 / rates[s] for s in sizes])
    slope, icpt = np.polyfit(xs, ms, 1)  # ms per commit against tracks already in the dataset
    writer_s = sum(icpt + slope * i for i in range(n_total)) / 1000
    need_ms = 1000 * per_track_s / workers
    bound_at = (need_ms - icpt) / slope if slope > 0 else float("inf")
    print(
        f"\nprojection for {n_total:,} tracks of {mean_audio_s:.0f} s on {workers} workers like these "
        f"({per_track_s:.1f} s per track per worker, measured):"
    )
    print(
        f"  compute alone: {n_total:,} x {per_track_s:.1f} s / {workers} = {compute_s / 3600:.2f} h, "
        f"i.e. a result every {need_ms:.0f} ms"
    )
    print(
        f"  the writer: {icpt:.0f} ms + {slope * 1000:.1f} ms per 1000 tracks already stored, per commit (fit to the "
        "table above); "
        f"{writer_s / 3600:.2f} h of commits for all {n_total:,}"
    )
    bms = np.array([1000 * B / batched[s] for s in sizes])  # ms per batched commit
    bslope, bicpt = np.polyfit(xs, bms, 1)
    batched_s = sum(bicpt + bslope * i for i in range(0, n_total, B)) / 1000
    print(
        f"  with --commit-batch {B}: {bicpt:.0f} ms + {bslope * 1000:.1f} ms per 1000 tracks per commit of {B}; "
        f"{batched_s / 3600:.2f} h of commits for all {n_total:,}, the job about "
        f"{max(compute_s, batched_s) / 3600:.2f} h"
    )
    print(
        f"  the writer keeps up while a commit takes under {need_ms:.0f} ms, i.e. "
        + (
            f"up to about {bound_at:,.0f} tracks in the dataset"
            if np.isfinite(bound_at) and bound_at > 0
            else "at any size"
            if not np.isfinite(bound_at)
            else "never: a commit on an empty dataset takes longer already"
        )
        + f"; the job takes about max(compute, writer) = {max(compute_s, writer_s) / 3600:.2f} h"
    )


def _job_for(template: Path, res: JobResult) -> Job:
    """The Job of a measured track, rebuilt from the template's tracks table (paths do not matter for commits)."""
    from choreo.dataset.music.extract import TrackingSettings, activation_settings, settings_key

    tr = Dataset.open(template).read("tracks").set_index("track_id").loc[res.track_id]
    act_key = settings_key(activation_settings())
    st = TrackingSettings(60.0, 180.0, 3 if tr["dance_type"] == "W" else 4)
    return Job(res.track_id, tr["dance_type"], "", tr["sha256"], act_key, st, None)


if __name__ == "__main__":
    main()
