"""Validate synthetic datasets of 10,000 and 100,000 dances (about 30 steps each), without audio decoding.

Target: < 10 s at 100,000 dances (3 M steps), growing linearly. Prints the time of
each stage for each size side by side, the time per 1,000 dances, and the growth
from the smallest size to each larger one (10x the dances at linear cost is 10x).
Run: python benchmarks/bench_validate.py [--dances 100000] (10,000 is always run beside it)
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from choreo.dataset.schema import coerce_frame
from choreo.dataset.store import Dataset
from choreo.dataset.validate import summary_line, validate


def synthetic(root: Path, n_dances: int, seed: int = 0) -> Dataset:
    rng = np.random.default_rng(seed)
    ds = Dataset.create(root)
    types = np.array(list("CRTW"))
    caus = [(f"{t}-{f}-1", t, 3 if t == "W" else 4) for t in types for f in range(1, 26)]
    n_tracks = n_dances // 2
    track_type = types[rng.integers(0, 4, n_tracks)]
    tracks = pd.DataFrame(
        {
            "track_id": [f"trk-{i}" for i in range(n_tracks)],
            "dance_type": track_type,
            "title": [f"Track {i}" for i in range(n_tracks)],
            "path": [f"audio/{i:064x}.mp3" for i in range(n_tracks)],
            "sha256": None,
            "duration_s": 240.0,
            "header_duration_s": 240.0,
            "sample_rate_hz": 44100,
            "n_channels": 2,
            "release_dance_id": None,
        }
    )
    lib = pd.DataFrame(
        {
            "cau": [c for c, _, _ in caus] + ["NIL", "SOD", "EOD"],
            "dance_type": [t for _, t, _ in caus] + [None] * 3,
            "kind": ["motion"] * len(caus) + ["special"] * 3,
            "n_beats": [b for _, _, b in caus] + [1, None, None],
            "figure": [int(c.split("-")[1]) for c, _, _ in caus] + [None] * 3,
            "variant": [1] * len(caus) + [None] * 3,
        }
    )
    c3d = pd.DataFrame(
        {
            "c3d_id": ["s1"],
            "sha256": [f"{1:064x}"],
            "path": [f"c3d/{1:064x}.c3d"],
            "frame_rate_hz": [80.0],
            "n_frames": [200_000],
            "first_frame": [0],
            "n_markers": [41],
            "units": ["mm"],
        }
    )
    frames = np.cumsum([0] + [b * 60 / {"C": 124, "R": 100, "T": 128, "W": 87}[t] * 80 for _, t, b in caus])
    clips = pd.DataFrame(
        {
            "clip_id": [f"{c}@s1" for c, _, _ in caus],
            "cau": [c for c, _, _ in caus],
            "c3d_id": "s1",
            "start_frame": frames[:-1],
            "end_frame": frames[1:],
            "frame_rate_hz": 80.0,
            "n_beats": [b for _, _, b in caus],
            "release_row": None,
            "release_half_start_frame": None,
            "release_half_end_frame": None,
        }
    )
    by_type = {t: [(c, b) for c, tt, b in caus if tt == t] for t in types}
    ch_rows, st_cid, st_pos, st_cau, st_start, st_nb = [], [], [], [], [], []
    for d in range(n_dances):
        tr = d % n_tracks
        t = track_type[tr]
        n = int(rng.integers(20, 41))
        pick = rng.integers(0, len(by_type[t]), n)
        nb = np.array([by_type[t][k][1] for k in pick])
        starts = np.concatenate([[0], np.cumsum(nb)[:-1]])
        bpm = {"C": 124, "R": 100, "T": 128, "W": 87}[t]
        start_s = 2.0
        ch_rows.append(
            (
                f"D{d}",
                1,
                f"DANCE_{t}_{d}",
                f"trk-{tr}",
                t,
                f"annotator{d % 7}",
                "approved",
                start_s,
                start_s + nb.sum() * 60 / bpm,
                None,
                "2026-01-01T00:00:00Z",
                None,
                None,
            )
        )
        st_cid += [f"D{d}"] * n
        st_pos += list(range(n))
        st_cau += [by_type[t][k][0] for k in pick]
        st_start += starts.tolist()
        st_nb += nb.tolist()
    ch = pd.DataFrame(
        ch_rows,
        columns=[
            "choreography_id",
            "revision",
            "name",
            "track_id",
            "dance_type",
            "annotator",
            "status",
            "start_s",
            "end_s",
            "grid_offset_beat",
            "created_at",
            "comment",
            "release_order",
        ],
    )
    st = pd.DataFrame(
        {
            "choreography_id": st_cid,
            "revision": 1,
            "position": st_pos,
            "cau": st_cau,
            "start_beat": st_start,
            "n_beats": st_nb,
        }
    )
    with ds.transaction("synthetic") as txn:
        for name, df in (
            ("tracks", tracks),
            ("caus", lib),
            ("c3d_files", c3d),
            ("clips", clips),
            ("choreographies", ch),
            ("steps", st),
        ):
            txn.write(name, coerce_frame(name, df))
    return ds


def run(n_dances: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        ds = synthetic(Path(tmp) / "ds", n_dances)
        build_s = time.perf_counter() - t
        m = ds.manifest()
        t, c = time.perf_counter(), time.process_time()
        rep = validate(ds, check_files=False)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
    return {
        "dances": m.tables["choreographies"].rows,
        "steps": m.tables["steps"].rows,
        "build_s": build_s,
        "wall_s": wall,
        "cpu_s": cpu,
        "rows": rep.rows_checked,
        "stages": rep.stages_s,
        "summary": summary_line(rep),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--dances", type=int, nargs="+", default=[100_000], help="sizes to run beside 10,000")
    a = ap.parse_args()
    sizes = sorted({10_000, *a.dances})
    results = []
    for n in sizes:
        r = run(n)
        print(
            f"{r['dances']:>7} dances, {r['steps']:>9} steps (built and written in {r['build_s']:.1f} s): "
            f"{r['summary']}",
            flush=True,
        )
        results.append(r)
    stages = list(results[-1]["stages"])
    w = 12
    print()
    print(
        f"{'[s]':<14}"
        + "".join(f"{r['dances']:>{w},}" for r in results)
        + "".join(f"{'x' + format(r['dances'] // results[0]['dances'], ','):>{w}}" for r in results[1:])
    )
    for st in stages + ["total"]:
        vals = [r["wall_s"] if st == "total" else r["stages"].get(st, 0.0) for r in results]
        growth = "".join(f"{v / vals[0]:>{w}.1f}" if vals[0] > 0 else f"{'-':>{w}}" for v in vals[1:])
        print(f"{st:<14}" + "".join(f"{v:>{w}.2f}" for v in vals) + growth)
    print(
        f"{'cpu [s]':<14}"
        + "".join(f"{r['cpu_s']:>{w}.2f}" for r in results)
        + "".join(f"{r['cpu_s'] / results[0]['cpu_s']:>{w}.1f}" for r in results[1:])
    )
    print(f"{'ms/1k dances':<14}" + "".join(f"{1e6 * r['wall_s'] / r['dances']:>{w}.0f}" for r in results))
    print(f"{'rows/s':<14}" + "".join(f"{r['rows'] / r['wall_s']:>{w},.0f}" for r in results))
    big = results[-1]
    print(
        f"\nvalidate: {big['wall_s']:.2f} s wall, {big['cpu_s']:.2f} s CPU at {big['dances']:,} dances (target < 10 "
        f"s: {'met' if big['wall_s'] < 10 else 'MISSED'}; "
        f"{os.getloadavg()[0]:.1f} load average over {os.cpu_count()} CPUs)"
    )


if __name__ == "__main__":
    main()
