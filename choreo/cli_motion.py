"""``choreo synthesize`` and ``choreo motion``: CAU sequences to dance motion, its transition models and their scores."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def cmd_synthesize(a: argparse.Namespace) -> int:
    from baselines.motion.synthesize import synthesize

    res = synthesize(Path(a.music), a.dance_type, Path(a.cau), Path(a.output), motion_run=Path(a.motion) if a.motion else None,
                     ds_path=Path(a.ds) if a.ds else None, fps=a.fps, blend_frames=a.blend_frames, method=a.method, seed=a.seed)
    for note in res.notes:
        print(f"warning: {note}", file=sys.stderr)
    d = res.dance
    print(f"{len(res.steps)} steps from {d.start_s:.2f} s, {d.n_frames} frames at {d.fps:g} fps; {len(d.junctions)} junctions by {res.transition}")
    ba, vj = res.beat_alignment, res.velocity_jumps
    print(f"beat alignment {ba.share:.2f} ({ba.n_music_beats} music beats, {ba.n_kinematic_beats} kinematic; {ba.signature}); "
          f"foot sliding {res.foot_sliding_mm_s:.0f} mm/s; velocity jumps at junctions {vj.at_junctions_mm_s:.0f} mm/s "
          f"against {vj.within_clips_mm_s:.0f} mm/s within clips")
    print(f"features {res.features_s:.1f} s, motion and files {res.motion_s:.1f} s")
    for name, p in res.paths.items():
        print(f"{name}: {p}")
    return 0


def register(sub) -> None:
    s = sub.add_parser("synthesize", help="make a dance for a music file: CAU sequence, motion, BVH, C3D and an HTML player",
                       description="Runs the features and a CAU run's prediction, turns the steps into motion from the dataset's clips "
                       "and writes OUT/sequence.json (release JSON), dance.bvh, joints.c3d and dance.html. CAUs without a clip hold "
                       "the pose (a warning names them). Exit 2 when nothing can be made (no clip at all, unreadable music or run).")
    s.add_argument("music")
    s.add_argument("--dance-type", required=True, choices=("C", "R", "T", "W"))
    s.add_argument("--cau", required=True, metavar="RUN", help="a CAU run ('choreo train cau')")
    s.add_argument("--motion", metavar="RUN", help="an inpainting run ('choreo motion train'); default: linear blending")
    s.add_argument("--ds", help="the dataset whose clips give the motion (default: the one the CAU run was trained on)")
    s.add_argument("-o", "--output", required=True, help="output directory")
    s.add_argument("--fps", type=float, default=30.0, help="frame rate of the written motion [frames/s]")
    s.add_argument("--blend-frames", type=int, default=32, help="linear blending window at each junction [frames at the clips' rate]")
    s.add_argument("--method", choices=("greedy", "sample", "beam"), default="greedy")
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=cmd_synthesize)
