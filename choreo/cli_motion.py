"""``choreo synthesize`` and ``choreo motion``: CAU sequences to dance motion, its transition models and their
scores."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from choreo.cli_models import DECODING_METHODS, DEFAULT_METHOD
from choreo.dataset.records import DANCE_TYPES


def cmd_synthesize(a: argparse.Namespace) -> int:
    from choreo.baselines.motion.synthesize import synthesize

    res = synthesize(
        Path(a.music),
        a.dance_type,
        Path(a.cau),
        Path(a.output),
        motion_run=Path(a.motion) if a.motion else None,
        ds_path=Path(a.ds) if a.ds else None,
        fps=a.fps,
        blend_frames=a.blend_frames,
        method=a.method,
        seed=a.seed,
        video=Path(a.video) if a.video else None,
    )
    for note in res.notes:
        print(f"warning: {note}", file=sys.stderr)
    d = res.dance
    print(
        f"{len(res.steps)} steps from {d.start_s:.2f} s, {d.n_frames} frames at {d.fps:g} fps; {len(d.junctions)} "
        f"junctions by {res.transition}"
    )
    ba, vj, ends = res.beat_alignment, res.velocity_jumps, res.span_end_jumps
    if ba is None or vj is None or ends is None:  # synthesize measures every dance it returns
        raise RuntimeError("the synthesized dance came back without its measures")
    print(
        f"beat alignment {ba.share:.2f} ({ba.n_music_beats} music beats, {ba.n_kinematic_beats} kinematic; "
        f"{ba.signature}); "
        f"foot sliding {res.foot_sliding_mm_s:.0f} mm/s; velocity jumps at junctions {vj.at_junctions_mm_s:.0f} mm/s, "
        f"at the transitions' ends {ends.at_junctions_mm_s:.0f} mm/s, "
        f"against {vj.within_clips_mm_s:.0f} mm/s within clips"
    )
    print(f"features {res.features_s:.1f} s, motion and files {res.motion_s:.1f} s")
    for name, p in res.paths.items():
        print(f"{name}: {p}")
    return 0


def cmd_motion_train(a: argparse.Namespace) -> int:
    from choreo.baselines.motion.inpainting import InpaintConfig
    from choreo.baselines.motion.train import InpaintTrainConfig, save_motion_run, train_inpainting
    from choreo.dataset.store import Dataset

    make = InpaintConfig.paper if a.paper_size else InpaintConfig
    cfg = make(frame_encoder=not a.no_frame_encoder, sub_models=not a.one_model, masked_input=a.masked_input)
    tcfg = InpaintTrainConfig(epochs=a.epochs, seed=a.seed, n_test_files=a.heldout)
    run = train_inpainting(Dataset.open(a.ds), cfg, tcfg, log=lambda m: print(m, file=sys.stderr, flush=True))
    save_motion_run(run, Path(a.output))
    best = min(run.history, key=lambda h: h["valid_loss"])
    untrained = run.history[0]["valid_loss"] if run.history[0]["epoch"] == 0 else None
    print(
        f"inpainting: best validation loss {best['valid_loss']:.4f} at epoch {best['epoch']} of "
        f"{run.train_config.epochs}"
        + (f" (untrained {untrained:.4f})" if untrained is not None else "")
        + f", {run.train_s / 60:.1f} min; "
        f"{run.n_windows['train']} training windows from {len(run.train_files)} recordings; "
        + (f"validated on {', '.join(run.valid_files)}; " if run.valid_files else "")
        + f"held out {', '.join(run.test_files)}"
    )
    print(f"run written to {a.output} (run.json, weights.safetensors)")
    return 0


def cmd_motion_evaluate(a: argparse.Namespace) -> int:
    from choreo.baselines.motion.blending import BLEND_WINDOWS, BlendConfig, LinearBlend
    from choreo.baselines.motion.train import load_motion_run, recordings, split_files, transition_scores
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    runs = {r: load_motion_run(Path(r)) for r in a.run}
    if runs:
        test = sorted({f for r in runs.values() for f in r.test_files})
    else:
        recs, _, _, _, _ = recordings(ds)
        test = split_files([r.c3d_id for r in recs], a.heldout, a.seed)[1]
    recs, _, parents, fps, _ = recordings(ds, test)
    print(
        f"held-out recordings {', '.join(test)}: {sum(r.local_quat.shape[0] for r in recs)} frames at {fps:g} fps; "
        f"{a.window}-frame windows every {a.stride} frames"
    )
    print("| transition | masked frames | geodesic distance per frame [rad] | windows | ms per window |")
    print("|---|---|---|---|---|")
    for w in BLEND_WINDOWS:
        s = transition_scores(recs, parents, {"b": LinearBlend(BlendConfig(w))}, a.window, w, a.stride)["b"]
        print(f"| linear blending | {w} | {s['geodesic_rad']:.3e} | {s['n_windows']} | {s['ms_per_window']:.2f} |")
    for name, run in runs.items():
        s = transition_scores(
            recs, parents, {"i": run.transition()}, run.config.window_frames, run.config.mask_frames, a.stride
        )["i"]
        print(
            f"| inpainting {name} | {run.config.mask_frames} | {s['geodesic_rad']:.3e} | {s['n_windows']} | "
            f"{s['ms_per_window']:.2f} |"
        )
    print(
        "geodesic distance: angle of R_pred R_true^T [rad], mean over the masked frames and the rotating joints (end "
        "sites and root excluded)"
    )
    return 0


def register(sub) -> None:
    s = sub.add_parser(
        "synthesize",
        help="make a dance for a music file: CAU sequence, motion, BVH, C3D and an HTML player",
        description="Runs the features and a CAU run's prediction, turns the steps into motion from the dataset's "
        "clips "
        "and writes OUT/sequence.json (release JSON), dance.bvh, joints.c3d and dance.html. CAUs without a clip hold "
        "the pose (a warning names them).",
        epilog="Exit 0: the files are written, even where CAUs without a clip hold the pose. Exit 2, with a message "
        "naming the cause and before anything is written, when there is nothing to make: the music or the CAU run "
        "does not read, the run names no dataset that exists (give --ds), no CAU has a clip of a stored C3D file, "
        "the model generates no step, or --fps is not positive. Exit 2 also when --video cannot be encoded (ffmpeg "
        "missing or failing): the other files are written first and stay. Exit 4: an internal error.",
    )
    s.add_argument("music", help="the music file (MP3, WAV, FLAC, OGG)")
    s.add_argument("--dance-type", required=True, choices=tuple(DANCE_TYPES))
    s.add_argument("--cau", required=True, metavar="RUN", help="a CAU run ('choreo train cau')")
    s.add_argument(
        "--motion", metavar="RUN", help="an inpainting run ('choreo motion train'); default: linear blending"
    )
    s.add_argument("--ds", help="the dataset whose clips give the motion (default: the one the CAU run was trained on)")
    s.add_argument("-o", "--output", required=True, help="output directory")
    s.add_argument("--fps", type=float, default=30.0, help="frame rate of the written motion [frames/s]")
    s.add_argument(
        "--blend-frames",
        type=int,
        default=32,
        help="linear blending window at each junction [frames at the clips' rate]",
    )
    s.add_argument("--method", choices=DECODING_METHODS, default=DEFAULT_METHOD)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument(
        "--video",
        metavar="OUT.mp4",
        help="also render the stick figure with the music as MP4 (H.264 + AAC by the ffmpeg that imageio-ffmpeg "
        "ships); without it, or if it fails, the other files are written and the command exits 2",
    )
    s.set_defaults(func=cmd_synthesize)

    s = sub.add_parser("motion", help="transition models between clips: train the inpainting model, score transitions")
    msub = s.add_subparsers(dest="what", required=True)
    s = msub.add_parser("train", help="train the spatial-temporal inpainting model on the dataset's solved recordings")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("-o", "--output", required=True, help="run directory")
    s.add_argument("--epochs", type=int, default=12)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--heldout", type=int, default=3, help="recordings held out for evaluation (chosen by the seed)")
    s.add_argument(
        "--paper-size",
        action="store_true",
        help="the paper's widths (84-channel coders, 32-channel U-Net): about 3x slower",
    )
    s.add_argument("--no-frame-encoder", action="store_true", help="ablation: the U-Net on the raw parameters")
    s.add_argument("--one-model", action="store_true", help="ablation: one model for joints and root")
    s.add_argument(
        "--masked-input",
        choices=("cubic", "blend", "zeros"),
        default="cubic",
        help="what the masked frames hold on input: a cubic curve through their neighbours with their velocity, "
        "the straight line between them, or zeros (the paper)",
    )
    s.set_defaults(func=cmd_motion_train)
    s = msub.add_parser(
        "evaluate", help="geodesic distance of filled transitions against held-out recordings: blending and runs"
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("--run", nargs="*", default=[], help="inpainting runs (their held-out recordings are scored)")
    s.add_argument("--heldout", type=int, default=3, help="without a run: recordings held out by the seed")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--window", type=int, default=192, help="window length for blending [frames]")
    s.add_argument("--stride", type=int, default=96, help="between scored windows [frames]")
    s.set_defaults(func=cmd_motion_evaluate)
