"""C3D files into a dataset: content-addressed storage, file facts, the per-marker gap report, reading markers back.

:func:`add_c3d_files` reads and checks every file before writing, records each
file (c3d_files) and each marker's gaps (c3d_markers) in one transaction;
:func:`gaps_table` reads that gap report back and :func:`load_markers` a stored
file's markers.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from choreo.dataset.accounts import require
from choreo.dataset.mocap.gaps import gap_report
from choreo.dataset.mocap.io import MarkerData, MocapError, read_c3d
from choreo.dataset.records import ID_PATTERN, C3dFile, C3dMarker
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import Dataset


@dataclass(frozen=True)
class Ingested:
    c3d_id: str
    status: str  # 'added', 'replaced', 'unchanged'
    n_frames: int
    n_markers: int
    frame_rate_hz: float
    markers_with_gaps: int
    notes: tuple[str, ...] = ()  # what the reader noticed (e.g. the header's frame range against POINT:FRAMES)


def marker_rows(c3d_id: str, d: MarkerData) -> list[C3dMarker]:
    rows = []
    for i, g in enumerate(gap_report(d.positions_mm, d.labels)):
        longest = g.longest
        subject = d.raw_labels[i].rsplit(":", 1)[0] if ":" in d.raw_labels[i] else None
        rows.append(
            C3dMarker(
                c3d_id=c3d_id,
                marker_index=i,
                label=d.labels[i],
                raw_label=d.raw_labels[i],
                subject=subject or None,
                n_missing_frames=g.n_missing_frames,
                missing_share=g.missing_share,
                n_gaps=g.n_gaps,
                longest_gap_frames=g.longest_gap_frames,
                longest_gap_start_frame=None if longest is None else longest[0],
            )
        )
    return rows


def add_c3d_files(
    ds: Dataset, paths: list[Path], ids: list[str] | None = None, *, actor: object = None
) -> list[Ingested]:
    """Store C3D files content-addressed and record their facts and per-marker gaps.

    ``ids`` default to the file stems. Every file is read and checked before
    anything is written; a bad file raises :class:`MocapError` naming it. A file
    already stored under its id with the same content is left as it is.
    ``actor``: with accounts, an admin's session (:func:`choreo.dataset.accounts.require`; None is not checked).
    """
    require(ds, actor, "manage_library")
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
        new_files.append(
            C3dFile(
                c3d_id=c3d_id,
                sha256=sha,
                path=rel,
                frame_rate_hz=d.frame_rate_hz,
                n_frames=d.n_frames,
                first_frame=d.first_frame,
                n_markers=d.n_markers,
                units="mm" if d.units.lower() == "mm" else d.units.lower(),
            )
        )
        new_markers += marker_rows(c3d_id, d)
        out.append(
            Ingested(
                c3d_id,
                "replaced" if isinstance(prev, str) and prev != digest else "added",
                d.n_frames,
                d.n_markers,
                d.frame_rate_hz,
                gaps,
                d.notes,
            )
        )
    if new_files:
        changed = {f.c3d_id for f in new_files}
        with ds.transaction(f"mocap add: {', '.join(sorted(changed))}") as txn:
            fdf = txn.read("c3d_files")
            mdf = txn.read("c3d_markers")
            txn.write(
                "c3d_files", pd.concat([fdf[~fdf["c3d_id"].isin(changed)], frame_from_records("c3d_files", new_files)])
            )
            txn.write(
                "c3d_markers",
                pd.concat([mdf[~mdf["c3d_id"].isin(changed)], frame_from_records("c3d_markers", new_markers)]),
            )
    return out


def file_row(ds: Dataset, c3d_id: str, files: pd.DataFrame | None = None) -> pd.Series:
    files = ds.read("c3d_files") if files is None else files
    row = files[files["c3d_id"] == c3d_id]
    if row.empty:
        raise MocapError(f"{ds.root}: no C3D file {c3d_id!r} in c3d_files; add it with 'choreo mocap add'")
    r = row.iloc[0]
    if pd.isna(r["path"]) or pd.isna(r["sha256"]):
        raise MocapError(
            f"{ds.root}: C3D file {c3d_id!r} is recorded but absent (it was missing at import); add the file with "
            "'choreo mocap add'"
        )
    return r


def read_stored(ds: Dataset, c3d_id: str, row: pd.Series) -> MarkerData:
    """Markers of a stored file, named by its id (the stored name is a hash)."""
    return dataclasses.replace(read_c3d(ds.resolve(str(row["path"]))), source=f"{c3d_id}.c3d")


def load_markers(ds: Dataset, c3d_id: str) -> tuple[MarkerData, str]:
    """The stored file's markers and its SHA-256."""
    r = file_row(ds, c3d_id)
    return read_stored(ds, c3d_id, r), str(r["sha256"])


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
    return m.sort_values(["missing_share", "c3d_id", "marker_index"], ascending=[False, True, True]).reset_index(
        drop=True
    )
