"""Stored skeletons: solve a file's skeleton, keep it as an NPZ blob with its rows, reuse it while current.

A skeleton is keyed by the C3D file's SHA-256 and the solver settings hash
(:meth:`SolveSettings.settings_hash`): re-running solves only what is missing or
stale, so a replaced file or changed settings give a new skeleton.

The NPZ blob (under ``skeleton/``) holds the :class:`SkeletonMotion` fields;
rotations and joint centres are stored as float32 and rotations renormalised on
reading.
"""

from __future__ import annotations

import io as _io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from choreo.dataset.mocap import skeleton as sk
from choreo.dataset.mocap.gaps import FillResult
from choreo.dataset.mocap.ingest import file_row, read_stored
from choreo.dataset.mocap.io import MarkerData, MocapError
from choreo.dataset.mocap.roles import fill_file
from choreo.dataset.records import Skeleton, SkeletonBone
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import Dataset, utc_time

SKELETON_DIR = "skeleton"


@dataclass(frozen=True, kw_only=True)
class Solved:
    c3d_id: str
    status: str  # 'solved' or 'up to date'
    settings_hash: str
    n_frames: int
    fk_mean_error_mm: float | None
    fk_p95_error_mm: float | None
    unsolved: tuple[str, ...]
    seconds: float = 0.0
    fk_errors_mm: np.ndarray | None = None  # (n,) every (frame, joint) error, when just solved


def solve_file(
    d: MarkerData, settings: sk.SolveSettings = sk.SolveSettings(), mapping: dict[str, str] | None = None
) -> tuple[sk.SkeletonMotion, FillResult]:
    """Gap-fill and solve one file's markers (pure: no dataset involved)."""
    filled = fill_file(d, settings.fill, mapping)
    left = [f"{g.label} frames [{g.start_frame}, {g.end_frame}) left unfilled: {g.method[6:]}" for g in filled.left]
    motion = sk.solve(filled.positions_mm, d.frame_rate_hz, settings, source=d.source)
    if left:
        motion = sk.SkeletonMotion(
            motion.joints,
            motion.parents,
            motion.offsets_mm,
            motion.local_quat,
            motion.root_position_mm,
            motion.joint_centres_mm,
            motion.frame_rate_hz,
            motion.unsolved + tuple(f"{d.source}: {x}" for x in left[:20]),
        )
    return motion, filled


def _motion_npz(m: sk.SkeletonMotion) -> bytes:
    buf = _io.BytesIO()
    np.savez(
        buf,
        joints=np.array(m.joints),
        parents=np.array(m.parents),
        offsets_mm=m.offsets_mm,
        local_quat=m.local_quat.astype(np.float32),
        root_position_mm=m.root_position_mm,
        joint_centres_mm=m.joint_centres_mm.astype(np.float32),
        frame_rate_hz=np.array(m.frame_rate_hz),
        unsolved=np.array(m.unsolved, dtype=str),
    )
    return buf.getvalue()


def _motion_from_npz(path: Path) -> sk.SkeletonMotion:
    with np.load(path, allow_pickle=False) as z:
        q = z["local_quat"].astype(np.float64)
        q /= np.linalg.norm(q, axis=2, keepdims=True)  # float32 storage: renormalise
        return sk.SkeletonMotion(
            tuple(str(x) for x in z["joints"]),
            tuple(int(x) for x in z["parents"]),
            z["offsets_mm"],
            q,
            z["root_position_mm"],
            z["joint_centres_mm"].astype(np.float64),
            float(z["frame_rate_hz"]),
            tuple(str(x) for x in z["unsolved"]),
        )


def solve_skeletons(
    ds: Dataset,
    c3d_ids: list[str] | None = None,
    settings: sk.SolveSettings = sk.SolveSettings(),
    mapping: dict[str, str] | None = None,
    force: bool = False,
    progress=None,
) -> list[Solved]:
    """Solve (or reuse) the skeleton of each C3D file; default: every file some clip uses.

    A stored skeleton is reused when its row has the file's current SHA-256 and
    the same settings hash and its blob exists; otherwise it is solved again.
    """
    import time

    h = settings.settings_hash(mapping)
    t = ds.read_tables(["c3d_files", "clips", "skeletons"])
    files = t["c3d_files"]
    if c3d_ids is None:
        used = set(t["clips"]["c3d_id"])
        c3d_ids = [
            c for c in files["c3d_id"] if c in used and isinstance(files.set_index("c3d_id")["sha256"].get(c), str)
        ]
        if not c3d_ids:
            raise MocapError(
                f"{ds.root}: no clip uses a stored C3D file; add files with 'choreo mocap add' or name them"
            )
    rows = {(r.c3d_id, r.settings_hash): r for r in t["skeletons"].itertuples()}
    results: list[Solved] = []
    new_rows: list[Skeleton] = []
    new_bones: list[SkeletonBone] = []
    for c3d_id in c3d_ids:
        fr = file_row(ds, c3d_id, files)
        prev = rows.get((c3d_id, h))
        if not force and prev is not None and prev.c3d_sha256 == fr["sha256"] and ds.resolve(prev.path).exists():
            results.append(
                Solved(
                    c3d_id=c3d_id,
                    status="up to date",
                    settings_hash=h,
                    n_frames=int(prev.n_frames),
                    fk_mean_error_mm=_opt(prev.fk_mean_error_mm),
                    fk_p95_error_mm=_opt(prev.fk_p95_error_mm),
                    unsolved=tuple(prev.unsolved) if isinstance(prev.unsolved, list) else (),
                )
            )
            continue
        t0 = time.perf_counter()
        d = read_stored(ds, c3d_id, fr)
        motion, _ = solve_file(d, settings, mapping)
        err = sk.fk_error_mm(motion)
        rel, _ = ds.store_bytes(_motion_npz(motion), SKELETON_DIR, ".npz")
        done = np.isfinite(motion.local_quat).all(axis=2) & np.isfinite(motion.joint_centres_mm).all(axis=2)  # (n, J)
        mean = float(err.mean()) if err.size else None
        p95 = float(np.percentile(err, 95)) if err.size else None
        subject = d.subject
        new_rows.append(
            Skeleton(
                c3d_id=c3d_id,
                settings_hash=h,
                c3d_sha256=str(fr["sha256"]),
                solver=sk.SOLVER,
                path=rel,
                subject=subject,
                frame_rate_hz=d.frame_rate_hz,
                n_frames=motion.n_frames,
                n_joints=len(motion.joints),
                solved_share=float(done.mean()),
                fk_mean_error_mm=mean,
                fk_p95_error_mm=p95,
                unsolved=list(motion.unsolved) or None,
                created_at=utc_time(),
            )
        )
        for k, name in enumerate(motion.joints):
            p = motion.parents[k]
            o = motion.offsets_mm[k]
            o = np.nan_to_num(o) if p >= 0 else np.zeros(3)
            new_bones.append(
                SkeletonBone(
                    c3d_id=c3d_id,
                    settings_hash=h,
                    joint=name,
                    parent=None if p < 0 else motion.joints[p],
                    offset_x_mm=float(o[0]),
                    offset_y_mm=float(o[1]),
                    offset_z_mm=float(o[2]),
                    length_mm=float(np.linalg.norm(o)),
                    solved_share=float(done[:, k].mean()),
                )
            )
        results.append(
            Solved(
                c3d_id=c3d_id,
                status="solved",
                settings_hash=h,
                n_frames=motion.n_frames,
                fk_mean_error_mm=mean,
                fk_p95_error_mm=p95,
                unsolved=motion.unsolved,
                seconds=time.perf_counter() - t0,
                fk_errors_mm=err,
            )
        )
        if progress:
            progress(results[-1])
    if new_rows:
        keys = {(r.c3d_id, r.settings_hash) for r in new_rows}
        with ds.transaction(f"mocap skeleton: {len(new_rows)} files") as txn:
            s, b = txn.read("skeletons"), txn.read("skeleton_bones")
            keep_s = (
                ~pd.Series(list(zip(s["c3d_id"], s["settings_hash"])), dtype=object).isin(keys).to_numpy(dtype=bool)
                if len(s)
                else np.ones(0, bool)
            )
            keep_b = (
                ~pd.Series(list(zip(b["c3d_id"], b["settings_hash"])), dtype=object).isin(keys).to_numpy(dtype=bool)
                if len(b)
                else np.ones(0, bool)
            )
            txn.write("skeletons", pd.concat([s[keep_s], frame_from_records("skeletons", new_rows)]))
            txn.write("skeleton_bones", pd.concat([b[keep_b], frame_from_records("skeleton_bones", new_bones)]))
    return results


def _opt(x) -> float | None:
    return None if x is None or pd.isna(x) else float(x)


def load_skeleton(
    ds: Dataset, c3d_id: str, settings: sk.SolveSettings = sk.SolveSettings(), mapping: dict[str, str] | None = None
) -> sk.SkeletonMotion:
    """The stored skeleton of a file when it is current, else a fresh solve (not stored)."""
    fr = file_row(ds, c3d_id)
    h = settings.settings_hash(mapping)
    s = ds.read("skeletons")
    hit = s[(s["c3d_id"] == c3d_id) & (s["settings_hash"] == h) & (s["c3d_sha256"] == fr["sha256"])]
    if not hit.empty and ds.resolve(str(hit.iloc[0]["path"])).exists():
        return _motion_from_npz(ds.resolve(str(hit.iloc[0]["path"])))
    return solve_file(read_stored(ds, c3d_id, fr), settings, mapping)[0]
