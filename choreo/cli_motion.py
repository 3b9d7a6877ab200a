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
        transition=a.transition,
        cut_margin_frames=a.cut_margin,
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
    import torch

    from choreo.baselines.motion.inpainting import InpaintConfig
    from choreo.baselines.motion.train import (
        InpaintTrainConfig,
        checkpoint_writer,
        read_train_state,
        save_motion_run,
        train_inpainting,
    )
    from choreo.dataset.store import Dataset

    torch.set_num_threads(a.threads)
    make = InpaintConfig.paper if a.paper_size else InpaintConfig
    cfg = make(frame_encoder=not a.no_frame_encoder, sub_models=not a.one_model, masked_input=a.masked_input)
    tcfg = InpaintTrainConfig(
        epochs=a.epochs,
        seed=a.seed,
        n_test_files=a.heldout,
        lr=a.lr,
        batch_size=a.batch_size,
        stride_frames=a.stride,
        mask_choices=tuple(a.span_frames),
        time_reversed=a.time_reversed,
        heldout_rule=a.heldout_rule,
        max_train_s=a.max_minutes * 60 if a.max_minutes else None,
    )
    out = Path(a.output)
    resume = read_train_state(out, cfg, tcfg) if a.resume else None
    run = train_inpainting(
        Dataset.open(a.ds),
        cfg,
        tcfg,
        log=lambda m: print(m, file=sys.stderr, flush=True),
        device=a.device,
        checkpoint=checkpoint_writer(out, cfg, tcfg),
        resume=resume,
    )
    save_motion_run(run, out)
    best = min(run.history, key=lambda h: h["valid_loss"])
    untrained = run.history[0]["valid_loss"] if run.history[0]["epoch"] == 0 else None
    print(
        f"inpainting: best validation loss {best['valid_loss']:.4f} at epoch {best['epoch']} of "
        f"{run.history[-1]['epoch']} run ({run.train_config.epochs} asked)"
        + (f" (untrained, the fill: {untrained:.4f})" if untrained is not None else "")
        + f", {run.train_s / 60:.1f} min; "
        f"{run.n_windows['train']} training windows from {len(run.train_files)} recordings; "
        + (f"validated on {', '.join(run.valid_files)}; " if run.valid_files else "")
        + f"held out {', '.join(run.test_files)}"
    )
    print(f"run written to {a.output} (run.json, weights.safetensors; checkpoint.* to resume with --resume)")
    return 0


def cmd_motion_evaluate(a: argparse.Namespace) -> int:
    import json

    import torch

    from choreo.baselines.motion.evaluate import junction_table
    from choreo.baselines.motion.io import write_json
    from choreo.baselines.motion.train import load_motion_run
    from choreo.dataset.store import Dataset

    torch.set_num_threads(a.threads)
    run = load_motion_run(Path(a.run)) if a.run else None
    table = junction_table(
        Dataset.open(a.ds),
        run,
        n_test=a.heldout,
        seed=a.seed,
        lengths=tuple(a.frames),
        cut_margin_frames=a.cut_margin,
    )
    if a.write and run is not None:
        write_json(Path(a.run) / "junctions.json", table.to_json())
    if a.format == "json":
        print(json.dumps(table.to_json(), indent=1))
        return 0
    print(
        f"real junctions of the held-out recordings {', '.join(table.test_files)}: {table.n_junctions} "
        f"({len(table.skipped)} spans skipped)"
    )
    print(
        "| method | frames | cut | L2Q | L2P [m] | NPSS | geodesic [rad] | foot skating [mm/s] | end jump [mm/s] "
        "| recorded end jump [mm/s] | junctions |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in table.rows:
        print(
            f"| {r['method']} | {r['frames']} | {r['cut']} | {r['l2q']:.3f} | {r['l2p']:.3f} | {r['npss']:.4f} | "
            f"{r['geodesic']:.3e} | {r['foot_skating_mm_s']:.0f} | {r['end_jump_mm_s']:.0f} | "
            f"{r.get('true_end_jump_mm_s', float('nan')):.0f} | {r['n_junctions']} |"
        )
    print(f"best by mean L2Q: {table.best()}; {table.signature}")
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
        "--motion",
        metavar="RUN",
        help="an inpainting run ('choreo motion train'); with --transition best it is used when its real-junction "
        "table ('choreo motion evaluate --write') ranks it first",
    )
    s.add_argument(
        "--transition",
        choices=("best", "zero-velocity", "slerp", "blend", "cubic", "inpainting"),
        default="best",
        help="what fills the junctions; best (default): the method with the lowest L2Q on the real-junction table "
        "(the cubic fill without a run); the line printed says which",
    )
    s.add_argument(
        "--cut-margin",
        type=int,
        default=16,
        metavar="N",
        help="move each span up to N frames (clips' rate) to where the poses either side agree best; 0: centred",
    )
    s.add_argument("--ds", help="the dataset whose clips give the motion (default: the one the CAU run was trained on)")
    s.add_argument("-o", "--output", required=True, help="output directory")
    s.add_argument("--fps", type=float, default=30.0, help="frame rate of the written motion [frames/s]")
    s.add_argument(
        "--blend-frames",
        type=int,
        default=32,
        help="frames filled at each junction, whatever the method [frames at the clips' rate]",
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
    s.add_argument("--epochs", type=int, default=12, help="epochs in all (a resumed run counts the earlier ones)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--heldout", type=int, default=3, help="recordings held out for evaluation (chosen by the seed)")
    s.add_argument(
        "--heldout-rule",
        choices=("any", "junctions"),
        default="any",
        help="draw the held-out recordings among all, or among those holding real junctions (one per dance type), "
        "so 'choreo motion evaluate' has junctions to score",
    )
    s.add_argument(
        "--span-frames",
        type=int,
        nargs="+",
        default=[],
        metavar="N",
        help="span lengths to train on, one drawn per batch (default: the model's 64); e.g. 16 32 64",
    )
    s.add_argument("--time-reversed", action="store_true", help="also train on every window played backwards")
    s.add_argument("--stride", type=int, default=48, help="between training windows [frames]")
    s.add_argument("--lr", type=float, default=1e-3)
    s.add_argument("--batch-size", type=int, default=48)
    s.add_argument(
        "--max-minutes", type=float, help="stop after the epoch that passes this wall time; --resume goes on"
    )
    s.add_argument(
        "--resume",
        action="store_true",
        help="continue from OUTPUT/checkpoint.* (written after every epoch) with the same options",
    )
    s.add_argument("--device", default="cpu", help="torch device: cpu (default), cuda, cuda:1, mps")
    s.add_argument("--threads", type=int, default=1, help="torch CPU threads (1 leaves a shared machine usable)")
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
        "evaluate",
        help="score transitions on real junctions of held-out recordings: L2Q, L2P, NPSS, geodesic, foot skating, "
        "velocity jumps; zero-velocity, slerp, blend, cubic and a run",
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("--run", help="an inpainting run (its held-out recordings are scored)")
    s.add_argument("--heldout", type=int, default=3, help="without a run: recordings held out by the seed")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--frames", type=int, nargs="+", default=[16, 32, 64], help="transition lengths [frames]")
    s.add_argument(
        "--cut-margin",
        type=int,
        default=0,
        metavar="N",
        help="also score spans moved by up to N frames to where the poses either side are closest",
    )
    s.add_argument("--format", choices=("markdown", "json"), default="markdown")
    s.add_argument("--write", action="store_true", help="store the table in RUN/junctions.json (synthesize reads it)")
    s.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    s.set_defaults(func=cmd_motion_evaluate)
