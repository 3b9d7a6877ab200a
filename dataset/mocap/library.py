"""Motion capture in a dataset: ingest, gaps, clips, skeletons, kinematic beats, exports.

Each function reads what it needs through :class:`dataset.store.Dataset`, checks
every input before writing, and writes in one transaction (or not at all). The
``choreo mocap`` commands are thin wrappers around these.

Derived data is keyed by what produced it: a skeleton by the C3D file's SHA-256
and the solver settings hash (:meth:`SolveSettings.settings_hash`), kinematic
beats by the file's SHA-256 and the clip's range. Re-running recomputes only what
is missing or stale, so a replaced file or changed settings give new results.
"""

from __future__ import annotations

import dataclasses
import io as _io
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from choreo.dataset.mocap import beats as kbeats
from choreo.dataset.mocap import skeleton as sk
from choreo.dataset.mocap.gaps import FillResult, FillSettings, fill_gaps, gap_report
from choreo.dataset.mocap.io import MarkerData, MocapError, read_c3d, write_bvh, write_c3d, write_html
from choreo.dataset.records import ID_PATTERN, C3dFile, C3dMarker, ClipKinematics, KinematicBeat, Skeleton, SkeletonBone, Clip
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import Dataset, utc_now

SKELETON_DIR = "skeleton"


# -- ingest -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Ingested:
    c3d_id: str
    status: str  # 'added', 'replaced', 'unchanged'
    n_frames: int
    n_markers: int
    frame_rate_hz: float
    markers_with_gaps: int
    notes: tuple[str, ...] = ()  # what the reader noticed (e.g. the header's frame range against POINT:FRAMES)


def _marker_rows(c3d_id: str, d: MarkerData) -> list[C3dMarker]:
    rows = []
    for i, g in enumerate(gap_report(d.positions_mm, d.labels)):
        longest = g.longest
        subject = d.raw_labels[i].rsplit(":", 1)[0] if ":" in d.raw_labels[i] else None
        rows.append(C3dMarker(c3d_id, i, d.labels[i], d.raw_labels[i], subject or None, g.n_missing_frames, g.missing_share, g.n_gaps,
                              g.longest_gap_frames, None if longest is None else longest[0]))
    return rows


def add_c3d_files(ds: Dataset, paths: list[Path], ids: list[str] | None = None) -> list[Ingested]:
    """Store C3D files content-addressed and record their facts and per-marker gaps.

    ``ids`` default to the file stems. Every file is read and checked before
    anything is written; a bad file raises :class:`MocapError` naming it. A file
    already stored under its id with the same content is left as it is.
    """
    paths = [Path(p) for p in paths]
    ids = ids or [p.stem for p in paths]
    if len(ids) != len(paths):
        raise MocapError(f"{len(paths)} files but {len(ids)} ids")
    if len(set(ids)) < len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise MocapError(f"two files would be stored under the same id {dup}; pass distinct ids")
    for i, p in zip(ids, paths):
        if not re.fullmatch(ID_PATTERN, i):
            raise MocapError(f"{p}: id {i!r} is not a valid C3D key (letters, digits, _.:@#+-)")
    data = [read_c3d(p) for p in paths]  # raises before anything is written
    from choreo.dataset.store import sha256_file

    digests = [sha256_file(p) for p in paths]
    known = ds.read_tables(["c3d_files", "c3d_markers"])
    files = known["c3d_files"].set_index("c3d_id")
    have_markers = set(known["c3d_markers"]["c3d_id"])
    out: list[Ingested] = []
    new_files: list[C3dFile] = []
    new_markers: list[C3dMarker] = []
    for c3d_id, p, d, digest in zip(ids, paths, data, digests):
        prev = files["sha256"].get(c3d_id) if c3d_id in files.index else None
        gaps = sum(1 for g in gap_report(d.positions_mm, d.labels) if g.n_gaps)
        if isinstance(prev, str) and prev == digest and c3d_id in have_markers:
            out.append(Ingested(c3d_id, "unchanged", d.n_frames, d.n_markers, d.frame_rate_hz, gaps, d.notes))
            continue
        rel, sha = ds.store_file(p, "c3d", ".c3d")
        new_files.append(C3dFile(c3d_id, sha, rel, d.frame_rate_hz, d.n_frames, d.first_frame, d.n_markers, "mm" if d.units.lower() == "mm" else d.units.lower()))
        new_markers += _marker_rows(c3d_id, d)
        out.append(Ingested(c3d_id, "replaced" if isinstance(prev, str) and prev != digest else "added", d.n_frames, d.n_markers, d.frame_rate_hz, gaps, d.notes))
    if new_files:
        changed = {f.c3d_id for f in new_files}
        with ds.transaction(f"mocap add: {', '.join(sorted(changed))}") as txn:
            fdf = txn.read("c3d_files")
            mdf = txn.read("c3d_markers")
            txn.write("c3d_files", pd.concat([fdf[~fdf["c3d_id"].isin(changed)], frame_from_records("c3d_files", new_files)]))
            txn.write("c3d_markers", pd.concat([mdf[~mdf["c3d_id"].isin(changed)], frame_from_records("c3d_markers", new_markers)]))
    return out


def _file_row(ds: Dataset, c3d_id: str, files: pd.DataFrame | None = None) -> pd.Series:
    files = ds.read("c3d_files") if files is None else files
    row = files[files["c3d_id"] == c3d_id]
    if row.empty:
        raise MocapError(f"{ds.root}: no C3D file {c3d_id!r} in c3d_files; add it with 'choreo mocap add'")
    r = row.iloc[0]
    if pd.isna(r["path"]) or pd.isna(r["sha256"]):
        raise MocapError(f"{ds.root}: C3D file {c3d_id!r} is recorded but absent (it was missing at import); add the file with 'choreo mocap add'")
    return r


def _read_stored(ds: Dataset, c3d_id: str, row: pd.Series) -> MarkerData:
    """Markers of a stored file, named by its id (the stored name is a hash)."""
    return dataclasses.replace(read_c3d(ds.resolve(str(row["path"]))), source=f"{c3d_id}.c3d")


def load_markers(ds: Dataset, c3d_id: str) -> tuple[MarkerData, str]:
    """The stored file's markers and its SHA-256."""
    r = _file_row(ds, c3d_id)
    return _read_stored(ds, c3d_id, r), str(r["sha256"])


# -- gaps -----------------------------------------------------------------------------------


def role_markers(d: MarkerData, mapping: dict[str, str] | None = None) -> np.ndarray:
    """(n_frames, 41, 3) [mm] of a file's markers in template role order (raises MocapError)."""
    try:
        roles = sk.resolve_roles(d.labels, mapping, source=d.source)
    except sk.TemplateError as exc:
        raise MocapError(str(exc)) from None
    return sk.role_array(d.positions_mm, roles)


def fill_file(d: MarkerData, settings: FillSettings = FillSettings(), mapping: dict[str, str] | None = None) -> FillResult:
    """Gap-fill a file's markers in role order (rigid clusters of the Plug-in Gait template)."""
    return fill_gaps(role_markers(d, mapping), sk.PLUG_IN_GAIT_ROLES, d.frame_rate_hz, settings, sk.RIGID_CLUSTERS)


def gaps_table(ds: Dataset, c3d_ids: list[str] | None = None, only_gaps: bool = True) -> pd.DataFrame:
    """Per-marker gaps as recorded at ingest (the c3d_markers table), worst first."""
    m = ds.read("c3d_markers")
    if c3d_ids:
        unknown = sorted(set(c3d_ids) - set(m["c3d_id"]))
        if unknown:
            raise MocapError(f"{ds.root}: no marker records for {unknown}; add the files with 'choreo mocap add'")
        m = m[m["c3d_id"].isin(c3d_ids)]
    if only_gaps:
        m = m[m["n_missing_frames"] > 0]
    return m.sort_values(["missing_share", "c3d_id", "marker_index"], ascending=[False, True, True]).reset_index(drop=True)


# -- clips ----------------------------------------------------------------------------------


def _check_range(ds: Dataset, c3d_id: str, start: float, end: float, files: pd.DataFrame) -> float:
    r = _file_row(ds, c3d_id, files)
    n = int(r["n_frames"])
    for name, v in (("start_frame", start), ("end_frame", end)):
        if not math.isfinite(v):
            raise MocapError(f"clip {name} must be a finite frame number, got {v}")
    if not (0 <= start < end <= n):
        raise MocapError(f"clip range [{start:g}, {end:g}) is not inside {c3d_id}'s {n} frames [0, {n}) or is empty; frames count from the first stored frame")
    return float(r["frame_rate_hz"])


def add_clip(ds: Dataset, clip_id: str, cau: str, c3d_id: str, start_frame: float, end_frame: float, n_beats: int | None) -> Clip:
    """Define a clip; frames are kept exactly as given (fractional allowed)."""
    with ds.transaction(f"mocap clip add {clip_id}") as txn:
        t = {k: txn.read(k) for k in ("clips", "caus", "c3d_files")}
        if clip_id in set(t["clips"]["clip_id"]):
            raise MocapError(f"{ds.root}: clip {clip_id!r} exists; use 'choreo mocap clip edit' to change it")
        if cau not in set(t["caus"]["cau"]):
            raise MocapError(f"{ds.root}: CAU {cau!r} is not in the library (caus table)")
        if n_beats is not None and n_beats < 1:
            raise MocapError(f"clip {clip_id}: n_beats must be at least 1, got {n_beats}")
        fps = _check_range(ds, c3d_id, start_frame, end_frame, t["c3d_files"])
        clip = Clip(clip_id, cau, c3d_id, float(start_frame), float(end_frame), fps, n_beats, None, None, None)
        txn.write("clips", pd.concat([t["clips"], frame_from_records("clips", [clip])]))
    return clip


def _drop_kinematics(txn, clip_ids: set[str]) -> None:
    for table in ("kinematic_beats", "clip_kinematics"):
        df = txn.read(table)
        if df["clip_id"].isin(clip_ids).any():
            txn.write(table, df[~df["clip_id"].isin(clip_ids)])


def edit_clip(ds: Dataset, clip_id: str, *, cau: str | None = None, start_frame: float | None = None, end_frame: float | None = None,
              n_beats: int | None = None) -> Clip:
    """Change a clip's CAU, range or beats; its kinematic beats are dropped when the range changes."""
    with ds.transaction(f"mocap clip edit {clip_id}") as txn:
        t = {k: txn.read(k) for k in ("clips", "caus", "c3d_files")}
        cl = t["clips"]
        hit = cl["clip_id"] == clip_id
        if not hit.any():
            raise MocapError(f"{ds.root}: no clip {clip_id!r}")
        r = cl[hit].iloc[0]
        new_cau = cau if cau is not None else str(r["cau"])
        if new_cau not in set(t["caus"]["cau"]):
            raise MocapError(f"{ds.root}: CAU {new_cau!r} is not in the library (caus table)")
        s = float(r["start_frame"]) if start_frame is None else float(start_frame)
        e = float(r["end_frame"]) if end_frame is None else float(end_frame)
        if n_beats is not None and n_beats < 1:
            raise MocapError(f"clip {clip_id}: n_beats must be at least 1, got {n_beats}")
        fps = _check_range(ds, str(r["c3d_id"]), s, e, t["c3d_files"])
        nb = n_beats if n_beats is not None else (None if pd.isna(r["n_beats"]) else int(r["n_beats"]))
        clip = Clip(clip_id, new_cau, str(r["c3d_id"]), s, e, fps, nb,
                    *(None if pd.isna(r[c]) else r[c] for c in ("release_row", "release_half_start_frame", "release_half_end_frame")))
        txn.write("clips", pd.concat([cl[~hit], frame_from_records("clips", [clip])]))
        if (s, e) != (float(r["start_frame"]), float(r["end_frame"])) or n_beats is not None:
            _drop_kinematics(txn, {clip_id})
    return clip


def delete_clip(ds: Dataset, clip_id: str) -> None:
    with ds.transaction(f"mocap clip delete {clip_id}") as txn:
        cl = txn.read("clips")
        if not (cl["clip_id"] == clip_id).any():
            raise MocapError(f"{ds.root}: no clip {clip_id!r}")
        txn.write("clips", cl[cl["clip_id"] != clip_id])
        _drop_kinematics(txn, {clip_id})


def clip_frame_indices(start_frame: float, end_frame: float, n_frames: int) -> tuple[int, int]:
    """Stored frames ``k`` with start <= k < end, as a slice [a, b) clipped to the file."""
    a = max(0, int(math.ceil(start_frame)))
    b = min(n_frames, int(math.ceil(end_frame)))
    return a, max(a, b)


# -- skeletons ------------------------------------------------------------------------------


@dataclass(frozen=True)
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


def solve_file(d: MarkerData, settings: sk.SolveSettings = sk.SolveSettings(), mapping: dict[str, str] | None = None) -> tuple[sk.SkeletonMotion, FillResult]:
    """Gap-fill and solve one file's markers (pure: no dataset involved)."""
    filled = fill_file(d, settings.fill, mapping)
    left = [f"{g.label} frames [{g.start_frame}, {g.end_frame}) left unfilled: {g.method[6:]}" for g in filled.left]
    motion = sk.solve(filled.positions_mm, d.frame_rate_hz, settings, source=d.source)
    if left:
        motion = sk.SkeletonMotion(motion.joints, motion.parents, motion.offsets_mm, motion.local_quat, motion.root_position_mm,
                                   motion.joint_centres_mm, motion.frame_rate_hz, motion.unsolved + tuple(f"{d.source}: {x}" for x in left[:20]))
    return motion, filled


def _motion_npz(m: sk.SkeletonMotion) -> bytes:
    buf = _io.BytesIO()
    np.savez(buf, joints=np.array(m.joints), parents=np.array(m.parents), offsets_mm=m.offsets_mm,
             local_quat=m.local_quat.astype(np.float32), root_position_mm=m.root_position_mm,
             joint_centres_mm=m.joint_centres_mm.astype(np.float32), frame_rate_hz=np.array(m.frame_rate_hz),
             unsolved=np.array(m.unsolved, dtype=str))
    return buf.getvalue()


def _motion_from_npz(path: Path) -> sk.SkeletonMotion:
    with np.load(path, allow_pickle=False) as z:
        q = z["local_quat"].astype(np.float64)
        q /= np.linalg.norm(q, axis=2, keepdims=True)  # float32 storage: renormalise
        return sk.SkeletonMotion(tuple(str(x) for x in z["joints"]), tuple(int(x) for x in z["parents"]), z["offsets_mm"], q,
                                 z["root_position_mm"], z["joint_centres_mm"].astype(np.float64), float(z["frame_rate_hz"]),
                                 tuple(str(x) for x in z["unsolved"]))


def solve_skeletons(ds: Dataset, c3d_ids: list[str] | None = None, settings: sk.SolveSettings = sk.SolveSettings(),
                    mapping: dict[str, str] | None = None, force: bool = False, progress=None) -> list[Solved]:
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
        c3d_ids = [c for c in files["c3d_id"] if c in used and isinstance(files.set_index("c3d_id")["sha256"].get(c), str)]
        if not c3d_ids:
            raise MocapError(f"{ds.root}: no clip uses a stored C3D file; add files with 'choreo mocap add' or name them")
    rows = {(r.c3d_id, r.settings_hash): r for r in t["skeletons"].itertuples()}
    results: list[Solved] = []
    new_rows: list[Skeleton] = []
    new_bones: list[SkeletonBone] = []
    for c3d_id in c3d_ids:
        fr = _file_row(ds, c3d_id, files)
        prev = rows.get((c3d_id, h))
        if not force and prev is not None and prev.c3d_sha256 == fr["sha256"] and ds.resolve(prev.path).exists():
            results.append(Solved(c3d_id, "up to date", h, int(prev.n_frames), _opt(prev.fk_mean_error_mm), _opt(prev.fk_p95_error_mm),
                                  tuple(prev.unsolved) if isinstance(prev.unsolved, list) else ()))
            continue
        t0 = time.perf_counter()
        d = _read_stored(ds, c3d_id, fr)
        motion, _ = solve_file(d, settings, mapping)
        err = sk.fk_error_mm(motion)
        rel, _ = ds.store_bytes(_motion_npz(motion), SKELETON_DIR, ".npz")
        done = np.isfinite(motion.local_quat).all(axis=2) & np.isfinite(motion.joint_centres_mm).all(axis=2)  # (n, J)
        mean = float(err.mean()) if err.size else None
        p95 = float(np.percentile(err, 95)) if err.size else None
        subject = d.subject
        new_rows.append(Skeleton(c3d_id, h, str(fr["sha256"]), sk.SOLVER, rel, subject, d.frame_rate_hz, motion.n_frames, len(motion.joints),
                                 float(done.mean()), mean, p95, list(motion.unsolved) or None, utc_now()))
        for k, name in enumerate(motion.joints):
            p = motion.parents[k]
            o = motion.offsets_mm[k]
            o = np.nan_to_num(o) if p >= 0 else np.zeros(3)
            new_bones.append(SkeletonBone(c3d_id, h, name, None if p < 0 else motion.joints[p], float(o[0]), float(o[1]), float(o[2]),
                                          float(np.linalg.norm(o)), float(done[:, k].mean())))
        results.append(Solved(c3d_id, "solved", h, motion.n_frames, mean, p95, motion.unsolved, time.perf_counter() - t0, err))
        if progress:
            progress(results[-1])
    if new_rows:
        keys = {(r.c3d_id, r.settings_hash) for r in new_rows}
        with ds.transaction(f"mocap skeleton: {len(new_rows)} files") as txn:
            s, b = txn.read("skeletons"), txn.read("skeleton_bones")
            keep_s = ~pd.Series(list(zip(s["c3d_id"], s["settings_hash"])), dtype=object).isin(keys).to_numpy(dtype=bool) if len(s) else np.ones(0, bool)
            keep_b = ~pd.Series(list(zip(b["c3d_id"], b["settings_hash"])), dtype=object).isin(keys).to_numpy(dtype=bool) if len(b) else np.ones(0, bool)
            txn.write("skeletons", pd.concat([s[keep_s], frame_from_records("skeletons", new_rows)]))
            txn.write("skeleton_bones", pd.concat([b[keep_b], frame_from_records("skeleton_bones", new_bones)]))
    return results


def _opt(x) -> float | None:
    return None if x is None or pd.isna(x) else float(x)


def load_skeleton(ds: Dataset, c3d_id: str, settings: sk.SolveSettings = sk.SolveSettings(), mapping: dict[str, str] | None = None) -> sk.SkeletonMotion:
    """The stored skeleton of a file when it is current, else a fresh solve (not stored)."""
    fr = _file_row(ds, c3d_id)
    h = settings.settings_hash(mapping)
    s = ds.read("skeletons")
    hit = s[(s["c3d_id"] == c3d_id) & (s["settings_hash"] == h) & (s["c3d_sha256"] == fr["sha256"])]
    if not hit.empty and ds.resolve(str(hit.iloc[0]["path"])).exists():
        return _motion_from_npz(ds.resolve(str(hit.iloc[0]["path"])))
    return solve_file(_read_stored(ds, c3d_id, fr), settings, mapping)[0]


# -- targets: a clip or a whole file ------------------------------------------------------------


@dataclass(frozen=True)
class Target:
    name: str
    c3d_id: str
    start: int  # first stored frame (inclusive)
    end: int  # exclusive
    clip: pd.Series | None


def resolve_target(ds: Dataset, name: str) -> Target:
    """A clip id (its frames) or a C3D id (all its frames)."""
    t = ds.read_tables(["clips", "c3d_files"])
    cl = t["clips"][t["clips"]["clip_id"] == name]
    if not cl.empty:
        c = cl.iloc[0]
        fr = _file_row(ds, str(c["c3d_id"]), t["c3d_files"])
        a, b = clip_frame_indices(float(c["start_frame"]), float(c["end_frame"]), int(fr["n_frames"]))
        if b <= a:
            raise MocapError(f"clip {name}: range [{c['start_frame']:g}, {c['end_frame']:g}) holds no stored frame of {c['c3d_id']} ({int(fr['n_frames'])} frames)")
        return Target(name, str(c["c3d_id"]), a, b, c)
    if name in set(t["c3d_files"]["c3d_id"]):
        fr = _file_row(ds, name, t["c3d_files"])
        return Target(name, name, 0, int(fr["n_frames"]), None)
    raise MocapError(f"{ds.root}: {name!r} is neither a clip nor a C3D file of the dataset")


# -- kinematic beats ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ClipBeats:
    clip_id: str
    n_kinematic_beats: int
    n_beats: int | None
    beat_hit_share: float | None


def detect_kinematic_beats(ds: Dataset, clip_ids: list[str] | None = None, settings: kbeats.BeatSettings = kbeats.BeatSettings(),
                           mapping: dict[str, str] | None = None) -> tuple[list[ClipBeats], list[str]]:
    """Detect and store kinematic beats of clips (default: every clip whose file is stored).

    Returns the per-clip summaries and the clips skipped, with why (absent file).
    """
    t = ds.read_tables(["clips", "c3d_files"])
    clips = t["clips"]
    if clip_ids is not None:
        unknown = sorted(set(clip_ids) - set(clips["clip_id"]))
        if unknown:
            raise MocapError(f"{ds.root}: no clips {unknown}")
        clips = clips[clips["clip_id"].isin(clip_ids)]
    files = t["c3d_files"].set_index("c3d_id")
    skipped: list[str] = []
    summaries: list[ClipBeats] = []
    beat_rows: list[KinematicBeat] = []
    kin_rows: list[ClipKinematics] = []
    cache: dict[str, tuple[MarkerData, np.ndarray]] = {}
    for c in clips.itertuples():
        sha = files["sha256"].get(c.c3d_id) if c.c3d_id in files.index else None
        if not isinstance(sha, str):
            skipped.append(f"{c.clip_id}: its C3D file {c.c3d_id} is absent")
            continue
        if c.c3d_id not in cache:
            d, _ = load_markers(ds, c.c3d_id)
            roles = role_markers(d, mapping)
            idx = [sk.PLUG_IN_GAIT_ROLES.index(e) for e in settings.effectors]
            cache[c.c3d_id] = (d, roles[:, idx])
        d, eff = cache[c.c3d_id]
        a, b = clip_frame_indices(float(c.start_frame), float(c.end_frame), d.n_frames)
        if b - a < 3:
            skipped.append(f"{c.clip_id}: range [{c.start_frame:g}, {c.end_frame:g}) holds {b - a} stored frames of {c.c3d_id}")
            continue
        try:
            kb = kbeats.detect(eff[a:b], d.frame_rate_hz, settings)
        except ValueError as exc:
            skipped.append(f"{c.clip_id}: {exc}")
            continue
        frames = a + kb.frames
        times = (frames - float(c.start_frame)) / d.frame_rate_hz
        keep = times >= 0
        frames, times = frames[keep], times[keep]
        for i, (f, ts, v, dr) in enumerate(zip(frames, times, kb.speed_mm_s[keep], kb.drop_mm_s[keep])):
            beat_rows.append(KinematicBeat(c.clip_id, i, float(f), float(ts), max(float(v), 0.0), max(float(dr), 0.0)))
        nb = None if pd.isna(c.n_beats) else int(c.n_beats)
        duration = (float(c.end_frame) - float(c.start_frame)) / d.frame_rate_hz
        hit = kbeats.beat_agreement(times, nb, duration, settings.tolerance_s) if nb else None
        kin_rows.append(ClipKinematics(c.clip_id, sha, settings.signature(), int(frames.size), nb, None if not nb else frames.size / nb, hit, settings.tolerance_s))
        summaries.append(ClipBeats(c.clip_id, int(frames.size), nb, hit))
    if kin_rows:
        done = {r.clip_id for r in kin_rows}
        with ds.transaction(f"mocap beats: {len(done)} clips") as txn:
            kb_df, ck = txn.read("kinematic_beats"), txn.read("clip_kinematics")
            txn.write("kinematic_beats", pd.concat([kb_df[~kb_df["clip_id"].isin(done)], frame_from_records("kinematic_beats", beat_rows)]))
            txn.write("clip_kinematics", pd.concat([ck[~ck["clip_id"].isin(done)], frame_from_records("clip_kinematics", kin_rows)]))
    return summaries, skipped


# -- exports and pictures ----------------------------------------------------------------------


def export_bvh(ds: Dataset, name: str, out: Path, unit: str = "cm", settings: sk.SolveSettings = sk.SolveSettings(),
               mapping: dict[str, str] | None = None) -> tuple[int, tuple[str, ...]]:
    """Write a clip's (or file's) skeleton motion as BVH. Returns (frames, what was not solved)."""
    scale = {"mm": 1.0, "cm": 0.1, "m": 0.001}
    if unit not in scale:
        raise MocapError(f"BVH unit must be one of {sorted(scale)}, got {unit!r}")
    tg = resolve_target(ds, name)
    motion = load_skeleton(ds, tg.c3d_id, settings, mapping).slice(tg.start, tg.end)
    write_bvh(out, sk.to_bvh(motion, scale[unit]))
    return motion.n_frames, motion.unsolved


def export_c3d(ds: Dataset, name: str, out: Path, what: str = "markers", settings: sk.SolveSettings = sk.SolveSettings(),
               mapping: dict[str, str] | None = None, filled: bool = False) -> int:
    """Write a clip's markers (as stored, or gap-filled) or joint centres as a C3D file. Returns frames."""
    tg = resolve_target(ds, name)
    fr = _file_row(ds, tg.c3d_id)
    if what == "joints":
        m = load_skeleton(ds, tg.c3d_id, settings, mapping)
        labels, pts = list(m.joints), m.joint_centres_mm
    elif what == "markers":
        d, _ = load_markers(ds, tg.c3d_id)
        if filled:
            labels, pts = list(sk.PLUG_IN_GAIT_ROLES), fill_file(d, settings.fill, mapping).positions_mm
        else:
            labels, pts = list(d.labels), d.positions_mm
    else:
        raise MocapError(f"export-c3d exports 'markers' or 'joints', got {what!r}")
    write_c3d(out, labels, pts[tg.start : tg.end], float(fr["frame_rate_hz"]))
    return tg.end - tg.start


def plot(ds: Dataset, name: str, out: Path, what: str = "skeleton", max_frames: int = 200,
         settings: sk.SolveSettings = sk.SolveSettings(), mapping: dict[str, str] | None = None) -> int:
    """Write a plotly 3D animation (markers or skeleton) of a clip or file as HTML. Returns frames shown."""
    from choreo.dataset.mocap.plot import animation_figure

    tg = resolve_target(ds, name)
    fr = _file_row(ds, tg.c3d_id)
    fps = float(fr["frame_rate_hz"])
    if what == "skeleton":
        m = load_skeleton(ds, tg.c3d_id, settings, mapping)
        fig = animation_figure(m.joint_centres_mm[tg.start : tg.end], m.joints, fps, bones=sk.bones(m), first_frame=tg.start, max_frames=max_frames, title=f"{name}: skeleton")
    elif what == "markers":
        d, _ = load_markers(ds, tg.c3d_id)
        fig = animation_figure(d.positions_mm[tg.start : tg.end], d.labels, fps, first_frame=tg.start, max_frames=max_frames, title=f"{name}: markers")
    else:
        raise MocapError(f"plot draws 'markers' or 'skeleton', got {what!r}")
    write_html(out, fig)
    return len(fig.frames)


def read_mapping(path: Path | None) -> dict[str, str] | None:
    """A mapping file: JSON object role -> marker label (raises MocapError naming the file)."""
    if path is None:
        return None
    try:
        raw = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MocapError(f"{path}: no such mapping file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise MocapError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(raw, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in raw.items()):
        raise MocapError(f"{path}: a mapping file is a JSON object of role -> marker label strings")
    return raw
