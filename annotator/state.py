"""What the pages share: the open dataset, read through the dataset layer and cached per dataset revision, and who is working.

Reads are cached by (dataset path, revision): any save bumps the revision, so
every page sees it at its next run, in this session or another browser's.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import streamlit as st

from dataset.choreography import latest
from dataset.music.grid import BeatGrid
from dataset.music.pipeline import DEFAULT_BEATS_PER_BAR
from dataset.store import Dataset, DatasetError
from dataset.validate import Report, validate


def dataset_path() -> Path:
    args = [a for a in sys.argv[1:] if not a.startswith("-")]
    if args:
        return Path(args[-1])
    from dataset.demo import ensure_demo

    return ensure_demo().root


@st.cache_data(show_spinner=False, max_entries=4)
def _tables(root: str, revision: int) -> dict[str, pd.DataFrame]:
    return Dataset.open(root).read_tables()


@st.cache_data(show_spinner="Validating...", max_entries=2)
def _report(root: str, revision: int) -> Report:
    return validate(Dataset.open(root), check_files=True, decode_audio=False)


def dataset() -> Dataset:
    return Dataset.open(dataset_path())


def revision() -> int:
    return dataset().manifest().revision


def tables() -> dict[str, pd.DataFrame]:
    ds = dataset()
    return _tables(str(ds.root), ds.manifest().revision)


def report() -> Report:
    ds = dataset()
    return _report(str(ds.root), ds.manifest().revision)


# -- who is working ------------------------------------------------------------------------


def annotator_box() -> str:
    """The sidebar's name field: asked once per browser tab and kept in the URL, so a reload keeps it."""
    if "annotator" not in st.session_state:
        st.session_state["annotator"] = st.query_params.get("annotator", "")
    name = st.sidebar.text_input("Your name", key="annotator", help="Recorded on every revision you save",
                                 placeholder="e.g. Ana Ruiz").strip()
    if name:
        st.query_params["annotator"] = name
        st.sidebar.caption(f"Saving as **{name}**")
    else:
        st.sidebar.warning("Enter your name to edit: every revision records who wrote it.")
    return name


def annotator() -> str:
    return str(st.session_state.get("annotator", "")).strip()


# -- grids and features, cached per revision -----------------------------------------------


@dataclass(frozen=True)
class TrackGrid:
    which: str  # 'corrected', 'detected' or 'implied' (from an annotation, when the track has no grid yet)
    grid: BeatGrid


@st.cache_data(show_spinner=False, max_entries=64)
def _grid(root: str, revision: int, track_id: str) -> TrackGrid | None:
    t = _tables(root, revision)
    beats = t["beats"][t["beats"]["track_id"] == track_id]
    tr = t["tracks"][t["tracks"]["track_id"] == track_id]
    bpb = DEFAULT_BEATS_PER_BAR.get(str(tr.iloc[0]["dance_type"]), 4) if len(tr) else 4
    for which in ("corrected", "detected"):
        rows = beats[beats["grid"] == which].sort_values("beat_index")
        if len(rows) >= 2:
            pos = rows["beat_in_bar"].fillna(0).to_numpy(np.int64)
            return TrackGrid(which, BeatGrid(rows["time_s"].to_numpy(float), pos, int(pos.max()) if pos.max() > 0 else bpb))
    return None


def grid(track_id: str) -> TrackGrid | None:
    ds = dataset()
    return _grid(str(ds.root), ds.manifest().revision, track_id)


def implied_grid(start_s: float, end_s: float | None, n_beats: int, duration_s: float, beats_per_bar: int) -> BeatGrid | None:
    """Evenly spaced beats at the tempo an annotation implies (start, end, beat budget), over the whole track.

    Shown, never stored, while a track has no beat grid, so a dance from the release
    can still be read on the beat; extracting features replaces it with the tracker's.
    """
    if end_s is None or not end_s > start_s or n_beats < 1:
        return None
    period = (end_s - start_s) / n_beats
    first = start_s - np.floor(start_s / period) * period
    t = np.arange(first, duration_s, period)
    if t.size < 2:
        return None
    k0 = int(round((start_s - first) / period))
    bib = ((np.arange(t.size) - k0) % beats_per_bar + 1).astype(np.int64)
    return BeatGrid(t, bib, beats_per_bar)


@st.cache_data(show_spinner="Reading the audio...", max_entries=8)
def envelope(root: str, rel_path: str, sha256: str) -> np.ndarray:
    """(n,) RMS envelope at 100 fps of a track's audio (cached by content).

    Decoded block by block, so a long MP3 never sits in memory whole (a 5-minute
    stereo track would be over 100 MB as float32).
    """
    import soundfile as sf

    from dataset.media import MediaError
    from dataset.music.figure import ENVELOPE_FPS

    path = Dataset.open(root).resolve(rel_path)
    out: list[np.ndarray] = []
    try:
        with sf.SoundFile(str(path)) as fh:
            hop = max(1, int(fh.samplerate // ENVELOPE_FPS))
            while (block := fh.read(hop * 4096, dtype="float32", always_2d=True)).shape[0] > 0:
                x = block.mean(axis=1)
                n = len(x) // hop
                if n:
                    out.append(np.sqrt(np.mean(x[: n * hop].reshape(n, hop) ** 2, axis=1)))
    except (sf.LibsndfileError, RuntimeError) as exc:
        raise MediaError(f"{path}: not a readable audio file ({exc})") from None
    return np.concatenate(out) if out else np.zeros(0, dtype=np.float32)


@st.cache_data(show_spinner=False, max_entries=8)
def activations(root: str, revision: int, track_id: str):
    from dataset.music.pipeline import load_activations

    try:
        return load_activations(Dataset.open(root), track_id)
    except DatasetError:
        return None


# -- the track overview --------------------------------------------------------------------

STATUS_ORDER = ("none", "draft", "submitted", "approved")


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
    rows = []
    for r in tr.itertuples():
        mine = ch[ch["track_id"] == r.track_id]
        g = grid(str(r.track_id))
        statuses = set(mine["status"].astype(str))
        # A track's status is its least advanced dance: 'approved' only when every dance is.
        status = "none" if mine.empty else min(statuses, key=STATUS_ORDER.index)
        rows.append({
            "track": r.track_id, "type": r.dance_type, "title": r.title,
            "length_s": None if pd.isna(r.duration_s) else round(float(r.duration_s), 1),
            "tempo_bpm": None if g is None else round(g.grid.tempo_bpm(), 1),
            "grid": "none" if g is None else g.which,
            "dances": len(mine), "status": status,
            "annotators": ", ".join(sorted(set(mine["annotator"].astype(str)))),
            "audio": "present" if isinstance(r.sha256, str) else "absent",
            "errors": errors.get(r.track_id, 0), "warnings": warnings.get(r.track_id, 0),
        })
    return pd.DataFrame(rows)
