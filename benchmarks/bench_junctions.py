"""Transitions on real junctions, the FID extractor and BVH angles: the tables of docs/researchers/motion.md.

Prints (and with --write-docs puts between the ``<!-- junctions:begin -->`` and ``<!-- junctions:end -->``
marks of docs/researchers/motion.md):

1. the real-junction table (:mod:`choreo.baselines.motion.evaluate`): zero-velocity, slerp, blend, cubic and
   the run on the junctions of the run's held-out recordings at 16, 32 and 64 frames, spans centred on the
   boundary and moved to the chosen cut;
2. the targets: the model's L2Q at 32 and 64 frames at least 30 % below slerp and below the cubic fill; the
   joint-velocity jumps at the spans' ends no larger than within clips; FID below every baseline with intervals
   that do not overlap;
3. the run's training curve (validation loss per span length against the fill it starts from);
4. the FID extractor's held-out reconstruction error against the PCA of as many components, and FID with
   bootstrap intervals on the junction windows and on all held-out windows, beside the real-vs-real noise floor;
5. BVH angles of the release's Tango dances with the chosen method: one Euler order (ZXY) for every joint
   against each joint's own order.

Run: nice -n 10 python benchmarks/bench_junctions.py --ds DS --run RUN [--fid-ae AE | --fid-out AE]
     [--cut-margin 16] [--write-docs]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import time
from pathlib import Path

import numpy as np
import torch

from choreo.baselines.motion.blending import apply_transitions
from choreo.baselines.motion.clips import load_clip_library
from choreo.baselines.motion.evaluate import junction_cases, junction_table
from choreo.baselines.motion.export import continuous_euler, dance_bvh, euler_report
from choreo.baselines.motion.fid import (
    MotionAETrainConfig,
    load_motion_ae,
    recording_windows,
    save_motion_ae,
    train_motion_ae,
    windows_fid,
)
from choreo.baselines.motion.junctions import junctions_from_clips
from choreo.baselines.motion.sequence import assemble, resample, step_timings
from choreo.baselines.motion.train import load_motion_run, recordings
from choreo.baselines.motion.transitions import baseline
from choreo.dataset.mocap import bvh
from choreo.dataset.mocap.io import BvhData
from choreo.dataset.store import Dataset

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT.parent / "shared" / "choreonet"
DOCS = ROOT / "docs" / "researchers" / "motion.md"
BASELINES = ("zero-velocity", "slerp", "blend", "cubic")


def methods(run, parents, n):
    out = {name: baseline(name, n, tuple(parents), run.config) for name in BASELINES}
    out["inpainting"] = run.transition(n)
    return out


def junction_section(table, run) -> list[str]:
    out = [
        f"Real junctions of the held-out recordings {', '.join(table.test_files)} ({table.n_junctions} junctions; "
        f"run trained on {len(run.train_files)} recordings, validated on {', '.join(run.valid_files) or '-'}):",
        "",
        "| method | frames | cut | L2Q | L2P [m] | NPSS | geodesic [rad] | foot skating [mm/s] | "
        "end jump [mm/s] | recorded there [mm/s] | junctions |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table.rows:
        out.append(
            f"| {r['method']} | {r['frames']} | {r['cut']} | {r['l2q']:.3f} | {r['l2p']:.3f} | {r['npss']:.4f} | "
            f"{r['geodesic']:.3e} | {r['foot_skating_mm_s']:.0f} | {r['end_jump_mm_s']:.0f} | "
            f"{r['true_end_jump_mm_s']:.0f} | {r['n_junctions']} |"
        )
    within = np.mean([r["within_clips_mm_s"] for r in table.rows])
    out += [
        "",
        f"Within clips (the same windows, every frame) the joint-velocity jump is {within:.0f} mm/s. "
        f"Settings: {table.signature}.",
        "",
    ]
    return out


def targets(table) -> list[str]:
    def row(m, n, cut="boundary"):
        return next(r for r in table.rows if r["method"] == m and r["frames"] == n and r["cut"] == cut)

    out = ["Targets (held-out real junctions, spans centred on the boundary):", ""]
    for n in (32, 64):
        model, slerp, cubic = row("inpainting", n), row("slerp", n), row("cubic", n)
        below = 1 - model["l2q"] / slerp["l2q"]
        out.append(
            f"- {n} frames: the model's L2Q {model['l2q']:.3f} is {below:.0%} below slerp's {slerp['l2q']:.3f} "
            f"(target >= 30 %: {'met' if below >= 0.30 else 'MISSED'}) and "
            f"{'below' if round(model['l2q'], 3) < round(cubic['l2q'], 3) else 'not below'} the cubic fill's "
            f"{cubic['l2q']:.3f} ({'met' if round(model['l2q'], 3) < round(cubic['l2q'], 3) else 'MISSED'})"
        )
    for m in ("inpainting", "cubic"):
        r = [row(m, n) for n in (16, 32, 64)]
        ok = all(x["end_jump_mm_s"] <= x["within_clips_mm_s"] for x in r)
        out.append(
            f"- {m}: end jumps "
            + ", ".join(f"{x['end_jump_mm_s']:.0f}" for x in r)
            + " mm/s at 16/32/64 frames against "
            + ", ".join(f"{x['within_clips_mm_s']:.0f}" for x in r)
            + f" within clips (target: no larger: {'met' if ok else 'MISSED'})"
        )
    out.append("")
    return out


def curve(run) -> list[str]:
    h = run.history
    keys = sorted(h[0].get("valid_by_frames", {}), key=int) if h else []
    out = [
        f"Training curve of {run.config.__class__.__name__} ({run.n_windows}; {run.train_s / 60:.1f} min wall on "
        f"{platform.machine()} with {os.cpu_count()} cores, 1 torch thread, nice 10, shared):",
        "",
        "| epoch | train loss | validation loss | " + " | ".join(f"valid, {k} frames" for k in keys) + " | min |",
        "|---|---|---|" + "---|" * len(keys) + "---|",
    ]
    for e in h:
        per = e.get("valid_by_frames", {})
        tl = f"{e['train_loss']:.4f}" if e["train_loss"] is not None else "(the fill)"
        out.append(
            f"| {e['epoch']} | {tl} | {e['valid_loss']:.4f} | "
            + " | ".join(f"{per.get(k, float('nan')):.4f}" for k in keys)
            + f" | {e['s'] / 60:.1f} |"
        )
    out.append("")
    return out


def fid_section(ds, run, ae_path, out_path) -> list[str]:
    recs, joints, parents, fps, _ = recordings(ds)
    t0 = time.perf_counter()
    if ae_path:
        ae = load_motion_ae(Path(ae_path))
    else:
        ae = train_motion_ae(
            recs, joints, parents, fps, tcfg=MotionAETrainConfig(), test_files=run.test_files, log=print
        )
        save_motion_ae(ae, Path(out_path))
    lines = [
        f"FID extractor ({ae.config.feature_dim}-d features of {ae.config.window_frames}-frame windows, trained "
        f"{ae.train_s / 60:.1f} min on {ae.n_windows} windows of the training recordings, held out "
        f"{', '.join(ae.test_files)}): held-out standardised MSE {ae.test_loss:.3f}, the training windows' "
        f"{ae.config.feature_dim}-component PCA {ae.pca_test_loss:.3f}.",
        "",
        "| windows | method | frames | FID, paired | 95 % interval | FID, half filled vs half real | 95 % interval "
        "| windows |",
        "|---|---|---|---|---|---|---|---|",
    ]
    test = {r.c3d_id: r for r in recs if r.c3d_id in run.test_files}
    js = [j for j in junctions_from_clips(ds.read("clips")) if j.c3d_id in test]
    T = ae.config.window_frames
    verdicts: list[str] = []
    for n in (16, 32, 64):
        cases, _ = junction_cases(js, test, tuple(parents), n, T)
        wins = [(test[c.junction.c3d_id], c.window_first, c.start, c.end) for c in cases]
        allw = [
            (r, a, (T - n) // 2, (T - n) // 2 + n) for r, a in recording_windows(list(test.values()), parents, T, 24)
        ]
        for label, w in (("junctions", wins), ("all held-out, every 24 frames", allw)):
            s = windows_fid(ae, w, tuple(parents), methods(run, parents, n))
            m = s["inpainting"]
            apart = all(m["high"] < s[b]["low"] for b in BASELINES)
            verdicts.append(
                f"- FID, {label}, {n} frames: the model {m['fid']:.3f} ({m['low']:.3f} - {m['high']:.3f}); best "
                f"baseline {min(BASELINES, key=lambda b: s[b]['fid'])} "
                f"{min(s[b]['fid'] for b in BASELINES):.3f}; below every baseline with intervals apart: "
                f"{'met' if apart else 'MISSED'}"
            )
            for name, v in s.items():
                paired = f"{v['fid']:.3f} | {v['low']:.3f} - {v['high']:.3f}" if np.isfinite(v["fid"]) else "- | -"
                lines.append(
                    f"| {label} | {name} | {n} | {paired} | "
                    f"{v['unpaired']:.2f} | {v['unpaired_low']:.2f} - {v['unpaired_high']:.2f} | {v['n_windows']} |"
                )
    lines += [
        "",
        f"(FID section: {time.perf_counter() - t0:.0f} s. Paired: each method's filled windows against the same "
        "windows real. Half filled vs half real: a random half of the windows filled against the other half real; "
        "'real halves' is the two halves both real, the noise floor. Intervals: 200 bootstrap resamples, "
        "percentiles moved by the bootstrap's bias.)",
        "",
        "FID targets:",
        "",
        *verdicts,
        "",
    ]
    return lines


def bvh_section(ds, run) -> list[str]:
    lib = load_clip_library(ds)
    dances = json.loads((SRC / "choreography" / "T.json").read_text())[:4]
    out = [
        "BVH angles of release Tango sequences (120 bpm, cubic fill over 32 frames at the chosen cuts, 30 fps): "
        "one order (ZXY) for every joint against each joint's own:",
        "",
        "| dance | frames | order | largest channel step [deg] | largest joint turn [deg] | "
        "channel beyond its joint [deg] | middle angles within 5 deg of +-90 |",
        "|---|---|---|---|---|---|---|",
    ]
    for dn in dances:
        steps = [(c, int(k)) for c, k in zip(dn["movements"], dn["durations"])]
        d = assemble(step_timings(steps, 0.5 * np.arange(4000), 0), lib)
        d = resample(apply_transitions(d, baseline("cubic", 32, d.parents, run.config), 16), 30.0)
        one = bvh.to_bvh(d.skeleton_motion())
        cols, c = [], 0
        for ch in one.channels:
            if ch:
                cols.append(c + ch.index("Zrotation"))
            c += len(ch)
        m = one.motion.copy()
        idx = np.array(cols)[:, None] + np.arange(3)
        m[:, idx] = continuous_euler(m[:, idx])
        zxy = euler_report(BvhData(one.names, one.parents, one.offsets, one.channels, one.frame_time_s, m))
        own = euler_report(dance_bvh(d))
        for label, r in (("ZXY", zxy), ("each joint's own", own)):
            out.append(
                f"| {dn['name']} | {d.n_frames} | {label} | {r['max_channel_jump_deg']:.0f} | "
                f"{r['max_joint_turn_deg']:.0f} | {r['max_excess_deg']:.1f} | {r['near_lock']} |"
            )
    out.append("")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ds", required=True)
    ap.add_argument("--run", required=True)
    ap.add_argument("--fid-ae", help="a trained FID autoencoder (default: train one on the run's training recordings)")
    ap.add_argument("--fid-out", default="artifacts/motion-ae")
    ap.add_argument("--cut-margin", type=int, default=16)
    ap.add_argument("--no-fid", action="store_true")
    ap.add_argument("--write-docs", action="store_true", help=f"replace the marked section of {DOCS}")
    a = ap.parse_args()
    torch.set_num_threads(1)
    ds = Dataset.open(Path(a.ds))
    run = load_motion_run(Path(a.run))
    t0 = time.perf_counter()
    table = junction_table(ds, run, cut_margin_frames=a.cut_margin)
    lines = [
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch "
        f"{torch.__version__}, 1 thread; table in {time.perf_counter() - t0:.0f} s.",
        "",
    ]
    lines += junction_section(table, run) + targets(table) + curve(run)
    if not a.no_fid:
        lines += fid_section(ds, run, a.fid_ae, a.fid_out)
    lines += bvh_section(ds, run)
    text = "\n".join(lines)
    print(text)
    if a.write_docs:
        doc = DOCS.read_text(encoding="utf-8")
        new, n = re.subn(
            r"(<!-- junctions:begin -->\n).*?(<!-- junctions:end -->)",
            lambda m: m.group(1) + text + "\n" + m.group(2),
            doc,
            flags=re.S,
        )
        if n != 1:
            raise SystemExit(f"{DOCS}: no <!-- junctions:begin --> ... <!-- junctions:end --> section to replace")
        DOCS.write_text(new, encoding="utf-8")


if __name__ == "__main__":
    main()
