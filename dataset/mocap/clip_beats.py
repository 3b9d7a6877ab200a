"""Kinematic beats of a dataset's clips: detected, compared with the clips' beat counts, stored.

Beats are keyed by the C3D file's SHA-256 and the clip's range: editing a clip's range or
beats drops them (:func:`choreo.dataset.mocap.clips.edit_clip`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from choreo.dataset.accounts import require
from choreo.dataset.mocap import beats as kbeats
from choreo.dataset.mocap import skeleton as sk
from choreo.dataset.mocap.clips import clip_frame_indices
from choreo.dataset.mocap.ingest import load_markers
from choreo.dataset.mocap.io import MarkerData, MocapError
from choreo.dataset.mocap.roles import role_markers
from choreo.dataset.records import ClipKinematics, KinematicBeat
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import Dataset


@dataclass(frozen=True)
class ClipBeats:
    clip_id: str
    n_kinematic_beats: int
    n_beats: int | None
    beat_hit_share: float | None


def detect_kinematic_beats(
    ds: Dataset,
    clip_ids: list[str] | None = None,
    settings: kbeats.BeatSettings = kbeats.BeatSettings(),
    mapping: dict[str, str] | None = None,
    *,
    actor: object = None,
) -> tuple[list[ClipBeats], list[str]]:
    """Detect and store kinematic beats of clips (default: every clip whose file is stored).

    Returns the per-clip summaries and the clips skipped, with why (absent file).
    ``actor``: with accounts, an admin's session (:func:`choreo.dataset.accounts.require`; None is not
    checked).
    """
    require(ds, actor, "manage_library")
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
            skipped.append(
                f"{c.clip_id}: range [{c.start_frame:g}, {c.end_frame:g}) holds {b - a} stored frames of {c.c3d_id}"
            )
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
            beat_rows.append(
                KinematicBeat(
                    clip_id=c.clip_id,
                    beat_index=i,
                    frame=float(f),
                    time_s=float(ts),
                    speed_mm_s=max(float(v), 0.0),
                    drop_mm_s=max(float(dr), 0.0),
                )
            )
        nb = None if pd.isna(c.n_beats) else int(c.n_beats)
        duration = (float(c.end_frame) - float(c.start_frame)) / d.frame_rate_hz
        hit = kbeats.beat_hit_share(times, nb, duration, settings.tolerance_s) if nb else None
        kin_rows.append(
            ClipKinematics(
                clip_id=c.clip_id,
                c3d_sha256=sha,
                method=settings.signature(),
                n_kinematic_beats=int(frames.size),
                n_beats=nb,
                kinematic_per_musical_beat=None if not nb else frames.size / nb,
                beat_hit_share=hit,
                tolerance_s=settings.tolerance_s,
            )
        )
        summaries.append(ClipBeats(c.clip_id, int(frames.size), nb, hit))
    if kin_rows:
        done = {r.clip_id for r in kin_rows}
        with ds.transaction(f"mocap beats: {len(done)} clips") as txn:
            kb_df, ck = txn.read("kinematic_beats"), txn.read("clip_kinematics")
            txn.write(
                "kinematic_beats",
                pd.concat([kb_df[~kb_df["clip_id"].isin(done)], frame_from_records("kinematic_beats", beat_rows)]),
            )
            txn.write(
                "clip_kinematics",
                pd.concat([ck[~ck["clip_id"].isin(done)], frame_from_records("clip_kinematics", kin_rows)]),
            )
    return summaries, skipped
