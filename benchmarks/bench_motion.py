"""Motion stage on the real release: training the inpainting model, the transition study, inpainting and synthesis
times.

Targets, so that the motion stage stays usable without a GPU: training the documented (CPU-sized) config on
2 CPU cores < 30 min; one transition inpainted < 50 ms; synthesis of a 3-minute song < 20 s after features.
Prints the geodesic-distance table (held-out recordings, 192-frame windows, the middle
masked) with the paper's Table 2 figures beside ours, then the FID table: a motion
autoencoder (:mod:`choreo.baselines.motion.fid`) trained on the training recordings, its
training time, and FID of the filled windows against the real ones.
Run: nice -n 10 python benchmarks/bench_motion.py [--ds DS] [--run RUN] [--epochs N] [--out RUN_DIR]
     [--no-fid | --fid-ae AE_DIR | --fid-epochs N --fid-out AE_DIR] [--music2quater [--m2q-s S --m2q-out DIR]]
(without --ds the release in ../shared/choreonet is imported into a temporary directory;
with --run an existing run is scored instead of training one; with --fid-ae an existing
autoencoder extracts the features instead of training one). --music2quater also trains the
direct music-to-quaternion baseline (:mod:`choreo.baselines.motion.music2quater`) for --m2q-s
seconds and prints its motion variance against the assembled dances' (without --ds the
release's music is then decoded and its features computed first, minutes).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from choreo.baselines.motion.blending import BLEND_WINDOWS, BlendConfig, LinearBlend, apply_transitions
from choreo.baselines.motion.clips import load_clip_library
from choreo.baselines.motion.export import dance_bvh, player_html
from choreo.baselines.motion.fid import (
    MotionAETrainConfig,
    load_motion_ae,
    save_motion_ae,
    train_motion_ae,
    transition_fid,
)
from choreo.baselines.motion.inpainting import InpaintConfig, InpaintModel
from choreo.baselines.motion.metrics import velocity_jumps
from choreo.baselines.motion.music2quater import (
    Music2QuaterConfig,
    Music2QuaterTrainConfig,
    dance_examples,
    save_music2quater,
    train_music2quater,
    variance_report,
)
from choreo.baselines.motion.sequence import assemble, resample, step_timings
from choreo.baselines.motion.train import (
    InpaintTrainConfig,
    InpaintTransition,
    load_motion_run,
    recordings,
    rotating_joints,
    save_motion_run,
    train_inpainting,
    transition_scores,
)
from choreo.dataset.store import Dataset

SRC = Path(__file__).resolve().parents[1].parent / "shared" / "choreonet"
PAPER_GEODESIC = {
    16: (1.72e-2, 1.24e-3),
    32: (1.80e-2, 1.31e-3),
    64: (1.95e-2, 1.33e-3),
}  # window: (blending, inpainting), Table 2
PAPER_ABLATION = {"without frame encoder": 2.02e-3, "without sub-models": 5.14e-3, "full model": 1.33e-3}  # Table 3
PAPER_FID = {16: (85.1, 76.9), 32: (75.8, 67.8), 64: (69.7, 63.9), 128: (105.4, 78.4)}  # the same, Table 2's FID
FID_STRIDE = 24  # FID windows every 24 frames: ~4x the geodesic table's, so the 16-d covariances rest on ~140 windows


def verdict(seconds: float, target: float, unit: str = "s") -> str:
    return f"{seconds:.2f} {unit} (target < {target:g} {unit}: {'met' if seconds < target else 'MISSED'})"


def untrained(run):
    """The run's model before training (the decoder's last layer at zero): it returns its input, the masked frames
    filled by ``masked_input``."""
    torch.manual_seed(0)
    return InpaintTransition(InpaintModel(run.model.n_rot_joints, run.config), run.config, run.parents)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ds")
    ap.add_argument("--run")
    ap.add_argument("--out", default="artifacts/motion-run")
    ap.add_argument("--epochs", type=int, default=InpaintTrainConfig().epochs)
    ap.add_argument("--no-fid", action="store_true", help="skip the FID table (and the autoencoder's training)")
    ap.add_argument("--fid-ae", help="an autoencoder run to extract FID features (default: train one)")
    ap.add_argument("--fid-out", default="artifacts/motion-ae", help="where a trained autoencoder is written")
    ap.add_argument("--fid-epochs", type=int, default=MotionAETrainConfig().epochs)
    ap.add_argument("--music2quater", action="store_true", help="train Music2Quater and print its motion variance")
    ap.add_argument(
        "--m2q-s", type=float, default=Music2QuaterTrainConfig().max_train_s, help="its training budget [s]"
    )
    ap.add_argument("--m2q-out", default="artifacts/music2quater", help="where the Music2Quater run is written")
    ap.add_argument(
        "--ablations",
        nargs="+",
        metavar="RUN",
        help="runs trained with 'choreo motion train --no-frame-encoder' / '--one-model': the paper's Table 3 "
        "(geodesic distance, and FID with --fid-ae) beside --run",
    )
    a = ap.parse_args()
    torch.set_num_threads(1)  # the machine is shared: one thread, as the documented figure
    with tempfile.TemporaryDirectory() as tmp:
        if a.ds:
            ds = Dataset.open(Path(a.ds))
        else:
            from choreo.dataset.recipes.choreonet import import_release

            import_release(SRC, Path(tmp) / "ds", decode_audio=a.music2quater)
            ds = Dataset.open(Path(tmp) / "ds")
            if a.music2quater:
                from choreo.dataset.music.pipeline import run_features

                t = time.perf_counter()
                run_features(ds, workers=2)
                print(f"music features of the release computed in {(time.perf_counter() - t) / 60:.1f} min", flush=True)
        if a.run:
            run = load_motion_run(Path(a.run))
            print(f"run {a.run}: trained {run.train_s / 60:.1f} min, {run.train_config.epochs} epochs")
        else:
            t, cpu = time.perf_counter(), time.process_time()
            run = train_inpainting(
                ds, InpaintConfig(), InpaintTrainConfig(epochs=a.epochs), log=lambda m: print(m, flush=True)
            )
            # wall time depends on what else the shared machine runs; the process's CPU time does not
            print(
                f"training {run.n_windows} windows x {run.train_config.epochs} epochs: "
                f"{verdict(run.train_s / 60, 30, 'min')} wall "
                f"(with data preparation {(time.perf_counter() - t) / 60:.1f} min wall, "
                f"{(time.process_time() - cpu) / 60:.1f} min CPU; "
                "1 torch thread, nice 10, shared 2-core CPU)"
            )
            save_motion_run(run, Path(a.out))
            print(f"run written to {a.out}")
        recs, joints, parents, fps, _ = recordings(ds, run.test_files)
        print(
            f"\nheld-out recordings {run.test_files}: {sum(r.local_quat.shape[0] for r in recs)} frames at {fps:g} fps"
        )
        print("| transition | masked frames | geodesic distance per frame [rad] | paper | windows | ms per window |")
        print("|---|---|---|---|---|---|")
        for w in BLEND_WINDOWS:
            s = transition_scores(recs, parents, {"b": LinearBlend(BlendConfig(w))}, 192, w, 96)["b"]
            paper = f"{PAPER_GEODESIC[w][0]:.2e}" if w in PAPER_GEODESIC else "-"
            print(
                f"| linear blending | {w} | {s['geodesic_rad']:.3e} | {paper} | {s['n_windows']} | "
                f"{s['ms_per_window']:.2f} |"
            )
        m = run.config.mask_frames
        if run.config.masked_input != "zeros":
            # the untrained model returns its input: what training starts from, so what it adds is the difference
            s = transition_scores(
                recs, parents, {"u": untrained(run)}, run.config.window_frames, run.config.mask_frames, 96
            )["u"]
            print(
                f"| the model's input, untrained ({run.config.masked_input} fill) | {m} | {s['geodesic_rad']:.3e} "
                f"| - | {s['n_windows']} | {s['ms_per_window']:.2f} |"
            )
        s = transition_scores(
            recs, parents, {"i": run.transition()}, run.config.window_frames, run.config.mask_frames, 96
        )["i"]
        paper = f"{PAPER_GEODESIC[m][1]:.2e}" if m in PAPER_GEODESIC else "-"
        print(
            f"| inpainting (CPU config, {run.train_config.epochs} epochs) | {m} | {s['geodesic_rad']:.3e} | {paper} "
            f"| {s['n_windows']} | {s['ms_per_window']:.2f} |"
        )
        print(f"one transition inpainted: {verdict(s['ms_per_window'], 50, 'ms')}")
        print(
            "geodesic distance: angle of R_pred R_true^T [rad], mean over the masked frames and the 14 rotating "
            "joints; "
            "the paper does not say how it normalises, so compare the ratio blending / inpainting, not the figures"
        )

        # synthesis of a 3-minute dance after features: a sequence of the release's CAUs with clips on a 120 bpm grid
        lib = load_clip_library(ds)
        caus = sorted(lib.clips)
        rng = np.random.default_rng(0)
        steps, beats = [], 0
        while beats < 360:
            c = caus[rng.integers(len(caus))]
            n = max(1, int(round(len(lib.clips[c].beat_frames))))
            steps.append((c, n))
            beats += n
        t = time.perf_counter()
        d = assemble(step_timings(steps, 0.5 + 0.5 * np.arange(400), 0), lib)
        d = resample(apply_transitions(d, run.transition()), 30.0)
        dance_bvh(d)
        player_html("bench", b"\0" * 1000, "audio/wav", d, [c for c, _ in steps])
        syn = time.perf_counter() - t
        print(
            f"synthesis of a {d.n_frames / d.fps / 60:.1f}-minute dance ({len(steps)} steps, {len(d.junctions)} "
            "junctions inpainted, "
            f"BVH and page built) after features: {verdict(syn, 20)}"
        )
        # the same dance's junctions as a viewer meets them: how much the joints' velocity jumps there
        raw = assemble(step_timings(steps, 0.5 + 0.5 * np.arange(400), 0), lib)
        # at the clips' rate: a filled span's velocity can jump where it meets the clips (its first and last frame),
        # not only at the junction in its middle (where a straight line has no jump at all)
        m = run.config.mask_frames
        print(
            f"| transition (the 3-minute dance, {raw.fps:g} fps, {m} frames filled) | velocity jump at the junctions "
            "[mm/s] | at the filled spans' ends [mm/s] | within clips [mm/s] |"
        )
        print("|---|---|---|---|")
        for name, model in (
            (f"linear blending, {m} frames", LinearBlend(BlendConfig(m))),
            (f"the model's input, untrained ({run.config.masked_input} fill)", untrained(run)),
            ("inpainting (the run)", run.transition()),
        ):
            dd = apply_transitions(raw, model)
            c = dd.joint_centres_mm()
            ends = [j - m // 2 + k for j in dd.junctions for k in (0, m)]
            at, edge = velocity_jumps(c, dd.fps, dd.junctions), velocity_jumps(c, dd.fps, ends)
            print(
                f"| {name} | {at.at_junctions_mm_s:.0f} | {edge.at_junctions_mm_s:.0f} | {at.within_clips_mm_s:.0f} |"
            )
        if not a.no_fid:
            fid_table(ds, run, a)
        if a.music2quater:
            music2quater_table(ds, a)
        if a.ablations:
            ablation_table(ds, run, [load_motion_run(Path(r)) for r in a.ablations], a)


def ablation_name(run) -> str:
    c = run.config
    if not c.frame_encoder and c.sub_models:
        return "without frame encoder"
    if c.frame_encoder and not c.sub_models:
        return "without sub-models"
    return "full model" if c.frame_encoder else "without frame encoder and sub-models"


def ablation_table(ds: Dataset, run, ablations: list, a: argparse.Namespace) -> None:
    """The paper's Table 3: each variant's geodesic distance (and FID, given --fid-ae) on the same held-out windows."""
    recs, _, parents, _, _ = recordings(ds, run.test_files)
    ae = load_motion_ae(Path(a.fid_ae)) if a.fid_ae else None
    print("\n| variant | masked frames | geodesic distance per frame [rad] | paper | FID | best validation loss |")
    print("|---|---|---|---|---|---|")
    for r in [run] + ablations:
        if sorted(r.test_files) != sorted(run.test_files):
            print(f"note: {ablation_name(r)} held out {r.test_files}, not {run.test_files}")
        m = r.config.mask_frames
        g = transition_scores(recs, parents, {"i": r.transition()}, r.config.window_frames, m, 96)["i"]
        f = transition_fid(ae, recs, parents, {"i": r.transition()}, m, FID_STRIDE)["i"]["fid"] if ae else None
        best = min(h["valid_loss"] for h in r.history)
        paper = PAPER_ABLATION.get(ablation_name(r))
        print(
            f"| {ablation_name(r)} | {m} | {g['geodesic_rad']:.3e} | {'-' if paper is None else f'{paper:.2e}'} | "
            f"{'-' if f is None else f'{f:.4f}'} | {best:.4f} |"
        )
    print("the same held-out windows as the geodesic table; every variant trained with the same epochs and seed")


def music2quater_table(ds: Dataset, a: argparse.Namespace) -> None:
    """Train Music2Quater on the dances with clip motion and print the held-out dances' motion variance."""
    t = time.perf_counter()
    tcfg, fps = Music2QuaterTrainConfig(max_train_s=a.m2q_s), Music2QuaterConfig().fps
    examples, joints, parents, skipped = dance_examples(ds, fps, tcfg.min_moved_share)
    print(
        f"\nMusic2Quater: {len(examples)} dances with music features and clip motion "
        f"({sum(e.n_frames for e in examples) / fps / 60:.0f} min at {fps:g} fps), {len(skipped)} left out "
        f"(e.g. {skipped[0] if skipped else '-'}); examples built in {time.perf_counter() - t:.0f} s"
    )
    run = train_music2quater(examples, joints, parents, tcfg=tcfg)
    save_music2quater(run, Path(a.m2q_out))
    h = run.history
    print(
        f"training: {len(h)} epochs in {run.train_s / 60:.1f} min wall (budget {a.m2q_s:g} s; 1 torch thread, nice 10, "
        f"shared 2-core CPU), loss {h[0]['train_loss']:.3f} -> {h[-1]['train_loss']:.3f}; written to {a.m2q_out}"
    )
    test = [e for e in examples if e.track_id in run.test_tracks]
    train = [e for e in examples if e.track_id not in run.test_tracks]
    print(f"held-out tracks {run.test_tracks}")
    print("| dance | frames | generated: all | first 5 s | after 5 s | target: all | first 5 s | after 5 s |")
    print("|---|---|---|---|---|---|---|---|")
    rows = variance_report(run, test)

    def cells(g: dict, tr: dict) -> str:
        return " | ".join(f"{d[x]:.4f}" for d in (g, tr) for x in ("all", "first", "later"))

    for r in rows:
        print(f"| {r['name']} | {r['n_frames']} | {cells(r['generated'], r['target'])} |")
    for what, rs in (("held-out mean", rows), ("training dances' mean", variance_report(run, train))):
        m = {
            k: {x: float(np.nanmean([r[k][x] for r in rs])) for x in ("all", "first", "later")}
            for k in ("generated", "target")
        }
        print(f"| {what} | {sum(r['n_frames'] for r in rs)} | {cells(m['generated'], m['target'])} |")
    print(
        f"motion variance: mean over the {len(rotating_joints(parents))} rotating joints of each joint's mean squared "
        "geodesic distance to its mean rotation [rad^2], over the whole dance, its first 5 s and the 5-s spans after "
        f"(averaged); the target is the dance's CAU sequence assembled from the clips at {fps:g} fps. "
        "The paper: Music2Quater collapses to a still pose"
    )


def fid_table(ds: Dataset, run, a: argparse.Namespace) -> None:
    """The autoencoder (trained on the run's training recordings, or loaded) and FID of each transition."""
    recs, joints, parents, fps, _ = recordings(ds)
    if a.fid_ae:
        ae = load_motion_ae(Path(a.fid_ae))
        print(f"\nautoencoder {a.fid_ae}: trained {ae.train_s / 60:.1f} min on {ae.n_windows} windows")
    else:
        tcfg = MotionAETrainConfig(epochs=a.fid_epochs, n_test_files=len(run.test_files), seed=run.train_config.seed)
        ae = train_motion_ae(recs, joints, parents, fps, tcfg=tcfg, test_files=run.test_files)
        save_motion_ae(ae, Path(a.fid_out))
        print(
            f"\nmotion autoencoder: {ae.n_windows} training windows x {tcfg.epochs} epochs in "
            f"{ae.train_s / 60:.1f} min wall (1 torch thread, nice 10, shared 2-core CPU); written to {a.fid_out}"
        )
    if sorted(ae.test_files) != sorted(run.test_files):
        print(f"note: the autoencoder held out {ae.test_files}, the inpainting run {run.test_files}")
    test = [r for r in recs if r.c3d_id in run.test_files]
    loss = f"{ae.test_loss:.3f}" if ae.test_loss is not None else "-"
    print(
        f"reconstruction error (standardised MSE): training {ae.history[-1]['train_loss']:.3f}, held-out {loss}; "
        f"{ae.config.feature_dim}-d features of {ae.config.window_frames}-frame windows"
    )
    print("| transition | masked frames | FID | paper | windows |")
    print("|---|---|---|---|---|")
    rows = [("linear blending", w, LinearBlend(BlendConfig(w)), 0) for w in BLEND_WINDOWS]
    if run.config.masked_input != "zeros":
        rows.append(
            (
                f"the model's input, untrained ({run.config.masked_input} fill)",
                run.config.mask_frames,
                untrained(run),
                None,
            )
        )
    rows.append(("inpainting (CPU config)", run.config.mask_frames, run.transition(), 1))
    for name, m, model, col in rows:
        s = transition_fid(ae, test, parents, {"m": model}, m, FID_STRIDE)["m"]
        paper = f"{PAPER_FID[m][col]:.1f}" if m in PAPER_FID and col is not None else "-"
        print(f"| {name} | {m} | {s['fid']:.4f} | {paper} | {s['n_windows']} |")
    print(
        f"FID: Fréchet distance of the autoencoder's features, the held-out recordings' windows (every {FID_STRIDE} "
        "frames, all solved) against the same windows with their middle filled; 0 = indistinguishable. "
        "The paper's extractor is another, so compare the order, not the figures"
    )


if __name__ == "__main__":
    main()
