"""Transition methods scored on real junctions, the way in-betweening research scores them.

Each held-out junction (:mod:`choreo.baselines.motion.junctions`) gives, for a
transition of ``n`` frames (16, 32, 64), one case: a window of
``window_frames`` recorded frames centred on the span, the span masked, every
method filling it from the frames around (:mod:`choreo.baselines.motion.transitions`),
and the recording's own frames as the truth. Per method and length the scores
are means over the cases (LaFAN1's L2Q, L2P and NPSS; :mod:`choreo.baselines.motion.metrics`):

``l2q``          global quaternions, L2 over joints, mean over the span's frames
``l2p``          root-relative joint centres [m], L2 over joints, mean over frames
``npss``         power-spectrum distance of the global quaternions over the span (all cases at once)
``geodesic``     the paper's geodesic distance per frame and rotating joint [rad]
``foot_skating_mm_s``  toe speed in floor contact over the span
``end_jump_mm_s``      joint-velocity jump where the span meets the known frames (mean of both ends)
``true_end_jump_mm_s`` the recording's own jump at those frames; ``within_clips_mm_s`` its mean over the windows

A window needs every frame solved and lying in the recording; junctions
without one are counted in ``skipped``. With ``cut_margin_frames`` the span is
first moved, by at most that many frames, to where the poses either side of it
are closest (:func:`choose_shift`, motion-graph style); it still covers the
boundary and lies inside the two clips.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from choreo.baselines.motion.blending import Transition
from choreo.baselines.motion.cuts import choose_shift, pose_features
from choreo.baselines.motion.junctions import Junction
from choreo.baselines.motion.metrics import (
    accelerations_mm_s,
    end_jumps_mm_s,
    foot_skating_mm_s,
    geodesic_per_frame,
    global_quat,
    l2p,
    l2q,
    npss,
)
from choreo.baselines.motion.train import Recording, rotating_joints
from choreo.dataset.mocap.skeleton import forward_kinematics

SIGNATURE = (
    "real-junctions/1 l2q=global quaternions (sign nearer truth) l2p=root-relative joint centres [m] "
    "npss=LaFAN1 fast_npss on global quaternions geodesic=rotating joints [rad] window={window} frames"
)


@dataclass(frozen=True, kw_only=True)
class JunctionCase:
    """One junction's transition of ``n_frames``: the window cut around it and where its span lies."""

    junction: Junction
    n_frames: int
    shift: int  # frames the span was moved from its place centred on the boundary (by the cut choice)
    window_first: int  # the window's first frame in the recording [frames]
    start: int  # the span in the window: [start, end)
    end: int


def junction_cases(
    junctions: list[Junction],
    recs: dict[str, Recording],
    parents: tuple[int, ...],
    n_frames: int,
    window_frames: int = 192,
    cut_margin_frames: int = 0,
) -> tuple[list[JunctionCase], list[str]]:
    """The cases of ``junctions`` whose recording is in ``recs`` for spans of ``n_frames``; and why the others
    were skipped."""
    if not 0 < n_frames < window_frames - 3:
        raise ValueError(f"a span of {n_frames} frames must leave known frames either side of {window_frames}")
    cases, skipped = [], []
    for j in junctions:
        r = recs.get(j.c3d_id)
        if r is None:
            continue
        shift = 0
        if cut_margin_frames:
            allowed = [s for s in range(-cut_margin_frames, cut_margin_frames + 1) if j.span_fits(n_frames, s)]
            lo = max(0, j.boundary_frame - n_frames // 2 - cut_margin_frames - 2)
            hi = min(len(r.solved), j.boundary_frame + n_frames + cut_margin_frames + 2)
            if allowed and r.solved[lo:hi].all() and r.offsets_mm is not None:
                c = forward_kinematics(parents, r.offsets_mm, r.local_quat[lo:hi], r.root_position_mm[lo:hi])
                a, b = j.span(n_frames)
                shift = choose_shift(pose_features(c, r.local_quat[lo:hi, 0]), (a - lo, b - lo), allowed)
        if not j.span_fits(n_frames, shift):
            skipped.append(f"{j.before_clip_id}|{j.after_clip_id}: a {n_frames}-frame span does not fit the clips")
            continue
        a, b = j.span(n_frames, shift)
        first = a - (window_frames - n_frames) // 2
        if first < 0 or first + window_frames > len(r.solved) or not r.solved[first : first + window_frames].all():
            skipped.append(f"{j.before_clip_id}|{j.after_clip_id}: its {window_frames}-frame window is not all solved")
            continue
        cases.append(
            JunctionCase(junction=j, n_frames=n_frames, shift=shift, window_first=first, start=a - first, end=b - first)
        )
    return cases, skipped


def score_cases(
    cases: list[JunctionCase],
    recs: dict[str, Recording],
    joints: tuple[str, ...],
    parents: tuple[int, ...],
    fps: float,
    method: Transition,
    window_frames: int = 192,
) -> dict:
    """The scores of one method on ``cases`` (see the module docstring), means over cases; empty cases give NaN."""
    if not cases:
        nan = float("nan")
        return {k: nan for k in ("l2q", "l2p", "npss", "geodesic", "foot_skating_mm_s", "end_jump_mm_s")} | {
            "n_junctions": 0
        }
    rot = np.isin(np.arange(len(joints)), rotating_joints(parents))
    per: dict[str, list[float]] = {k: [] for k in ("l2q", "l2p", "geodesic", "foot", "jump", "true_jump", "within")}
    pred_seq, true_seq = [], []
    secs = 0.0
    for c in cases:
        r = recs[c.junction.c3d_id]
        w = slice(c.window_first, c.window_first + window_frames)
        q, p = r.local_quat[w], r.root_position_mm[w]
        t0 = time.perf_counter()
        fq, fp = method.fill(q, p, c.start, c.end)
        secs += time.perf_counter() - t0
        span = slice(c.start, c.end)
        mask = np.zeros(window_frames, dtype=bool)
        mask[span] = True
        gq_t, gq_p = global_quat(parents, q[span]), global_quat(parents, fq[span])
        gq_p = np.where((np.sum(gq_p * gq_t, axis=-1) < 0)[..., None], -gq_p, gq_p)
        ct = forward_kinematics(parents, r.offsets_mm, q, p)
        cp = forward_kinematics(parents, r.offsets_mm, fq, fp)
        per["l2q"].append(l2q(gq_p, gq_t))
        per["l2p"].append(l2p(cp[span], ct[span]))
        per["geodesic"].append(geodesic_per_frame(fq, q, mask, rot))
        per["foot"].append(foot_skating_mm_s(cp, joints, fps, mask))
        per["jump"].append(end_jumps_mm_s(cp, fps, c.start, c.end))
        per["true_jump"].append(end_jumps_mm_s(ct, fps, c.start, c.end))
        per["within"].append(float(accelerations_mm_s(ct, fps)[1:-1].mean()))
        pred_seq.append(gq_p.reshape(len(gq_p), -1))
        true_seq.append(gq_t.reshape(len(gq_t), -1))
    return {
        "l2q": float(np.mean(per["l2q"])),
        "l2p": float(np.mean(per["l2p"])),
        "npss": npss(np.stack(pred_seq), np.stack(true_seq)),
        "geodesic": float(np.mean(per["geodesic"])),
        "foot_skating_mm_s": float(np.mean(per["foot"])),
        "end_jump_mm_s": float(np.mean(per["jump"])),
        "true_end_jump_mm_s": float(np.mean(per["true_jump"])),
        "within_clips_mm_s": float(np.mean(per["within"])),
        "n_junctions": len(cases),
        "mean_shift_frames": float(np.mean([abs(c.shift) for c in cases])),
        "ms_per_transition": 1000 * secs / len(cases),
    }


def evaluate_junctions(
    junctions: list[Junction],
    recs: dict[str, Recording],
    joints: tuple[str, ...],
    parents: tuple[int, ...],
    fps: float,
    methods: dict[str, object],
    lengths: tuple[int, ...] = (16, 32, 64),
    window_frames: int = 192,
    cut_margin_frames: int = 0,
) -> tuple[list[dict], list[str]]:
    """Rows ``{"method", "frames", "cut", ...scores}`` for every method and length, and what was skipped.

    ``methods``: name -> a Transition, or a function of the span length returning one (the baselines take it).
    """
    rows, skipped = [], []
    for n in lengths:
        cases, sk = junction_cases(junctions, recs, parents, n, window_frames, cut_margin_frames)
        skipped += [f"{n} frames: {s}" for s in sk]
        for name, m in methods.items():
            model = m(n) if callable(m) and not hasattr(m, "fill") else m
            s = score_cases(cases, recs, joints, parents, fps, model, window_frames)
            rows.append({"method": name, "frames": n, "cut": "chosen" if cut_margin_frames else "boundary", **s})
    return rows, skipped


@dataclass
class JunctionTable:
    rows: list[dict]
    test_files: list[str]
    n_junctions: int  # held-out junctions (before the windows' checks)
    skipped: list[str]
    signature: str

    def best(self, frames: int | None = None) -> str:
        """The method with the lowest mean L2Q over the lengths (or at ``frames``), over the boundary cuts."""
        rows = [r for r in self.rows if r["cut"] == "boundary" and (frames is None or r["frames"] == frames)]
        names = sorted({r["method"] for r in rows})
        score = {m: np.mean([r["l2q"] for r in rows if r["method"] == m]) for m in names}
        return min(names, key=lambda m: (score[m], m))

    def to_json(self) -> dict:
        return {
            "rows": self.rows,
            "test_files": self.test_files,
            "n_junctions": self.n_junctions,
            "best": self.best() if self.rows else None,
            "signature": self.signature,
        }


def junction_table(
    ds,
    run=None,
    *,
    n_test: int = 3,
    seed: int = 0,
    lengths: tuple[int, ...] = (16, 32, 64),
    cut_margin_frames: int = 0,
    recs: list[Recording] | None = None,
    log=None,
) -> JunctionTable:
    """The real-junction table of a dataset: the baselines and ``run`` (an InpaintRun, optional) on the junctions
    of its held-out recordings (without a run: ``n_test`` drawn by ``seed`` among recordings with junctions).

    With ``cut_margin_frames`` the rows are given twice: spans centred on the boundary and spans moved to the
    chosen cut. ``recs``: the dataset's solved recordings when the caller has them already.
    """
    from choreo.baselines.motion.junctions import dance_types, junction_heldout, junctions_from_clips
    from choreo.baselines.motion.train import recordings
    from choreo.baselines.motion.transitions import baseline

    clips = ds.read("clips")
    junctions = junctions_from_clips(clips)
    if recs is None:
        recs, joints, parents, fps, _ = recordings(ds)
    else:
        from choreo.dataset.mocap.skeleton_store import load_skeleton

        m = load_skeleton(ds, recs[0].c3d_id)
        joints, parents, fps = m.joints, m.parents, m.frame_rate_hz
    if run is not None:
        test = sorted(run.test_files)
        window = run.config.window_frames
    else:
        test = junction_heldout([r.c3d_id for r in recs], junctions, n_test, seed, dance_types(clips))[1]
        window = 192
    held = [j for j in junctions if j.c3d_id in test]
    by_id = {r.c3d_id: r for r in recs if r.c3d_id in test}
    cfg = run.config if run is not None else None
    methods: dict[str, object] = {
        "zero-velocity": lambda n: baseline("zero-velocity", n),
        "slerp": lambda n: baseline("slerp", n),
        "blend": lambda n: baseline("blend", n),
        "cubic": lambda n: baseline("cubic", n, tuple(parents), cfg),
    }
    if run is not None:
        methods["inpainting"] = run.transition()
    rows, skipped = evaluate_junctions(held, by_id, tuple(joints), tuple(parents), fps, methods, lengths, window)
    if cut_margin_frames:
        more, _ = evaluate_junctions(
            held, by_id, tuple(joints), tuple(parents), fps, methods, lengths, window, cut_margin_frames
        )
        rows += more
    return JunctionTable(
        rows=rows,
        test_files=test,
        n_junctions=len(held),
        skipped=sorted(set(skipped)),
        signature=SIGNATURE.format(window=window) + f" fps={fps:g} cut_margin={cut_margin_frames}",
    )
