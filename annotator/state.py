"""What the pages share: the open dataset, read through the dataset layer and cached per revision."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import streamlit as st

from dataset.choreography import latest
from dataset.store import Dataset
from dataset.validate import Report, validate


def dataset_path() -> Path:
    args = [a for a in sys.argv[1:] if not a.startswith("-")]
    if args:
        return Path(args[-1])
    from dataset.demo import ensure_demo

    return ensure_demo().root


@st.cache_data(show_spinner=False)
def _tables(root: str, revision: int) -> dict[str, pd.DataFrame]:
    return Dataset.open(root).read_tables()


@st.cache_data(show_spinner="Validating...")
def _report(root: str, revision: int) -> Report:
    return validate(Dataset.open(root), check_files=True, decode_audio=False)


def dataset() -> Dataset:
    return Dataset.open(dataset_path())


def tables() -> dict[str, pd.DataFrame]:
    ds = dataset()
    return _tables(str(ds.root), ds.manifest().revision)


def report() -> Report:
    ds = dataset()
    return _report(str(ds.root), ds.manifest().revision)


def track_overview() -> pd.DataFrame:
    """One row per track: type, length, tempo, dances, annotation status, findings."""
    t = tables()
    tr, ch = t["tracks"], latest(t["choreographies"])
    rep = report()
    errors: dict[str, int] = {}
    warnings: dict[str, int] = {}
    names = dict(zip(ch["name"].astype(str), ch["track_id"].astype(str)))
    for f in rep.findings:
        tid = f.key if f.table == "tracks" else names.get(f.key.split(" ")[0])
        if tid is None:
            continue
        bucket = errors if f.severity == "error" else warnings if f.severity == "warning" else None
        if bucket is not None:
            bucket[tid] = bucket.get(tid, 0) + 1
    grids = t["beats"]
    rows = []
    for r in tr.itertuples():
        mine = ch[ch["track_id"] == r.track_id]
        g = grids[grids["track_id"] == r.track_id]["time_s"].to_numpy(dtype=float)
        tempo = 60.0 / float(pd.Series(g).diff().median()) if len(g) > 2 else None
        rows.append({
            "track": r.track_id, "type": r.dance_type, "title": r.title,
            "length_s": None if pd.isna(r.duration_s) else round(float(r.duration_s), 1),
            "tempo_bpm": None if tempo is None else round(tempo, 1),
            "dances": len(mine),
            "status": "none" if mine.empty else ", ".join(sorted(set(mine["status"].astype(str)))),
            "audio": "present" if isinstance(r.sha256, str) else "absent",
            "errors": errors.get(r.track_id, 0), "warnings": warnings.get(r.track_id, 0),
        })
    return pd.DataFrame(rows)
