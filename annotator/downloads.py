"""What the Export page hands out as downloads: the tables, the release layout, one dance (bytes, built in memory).

Release exports go through :func:`choreo.dataset.recipes.choreonet.export_release` into
a private temporary directory outside the dataset, which is zipped and removed.
"""

from __future__ import annotations

import hashlib
import io
import json
import tempfile
import zipfile
from pathlib import Path

import pandas as pd

from choreo.dataset.card import CARD_NAME
from choreo.dataset.choreography import current_revision
from choreo.dataset.store import MANIFEST_NAME, Dataset, DatasetError


def tables_zip(ds: Dataset, with_media: bool = False) -> bytes:
    """The dataset as a zip that unpacks to a dataset: ``dataset.json``, the card and each table's
    Parquet file byte for byte under the name the manifest gives it (so checksums, column
    descriptions and not-null flags are the stored ones), from one manifest.

    ``with_media`` adds every file the tables reference (audio, C3D, features, skeletons), so that
    ``choreo validate`` with its file checks gives the dataset's own findings; without it the
    unpacked folder validates with ``--no-files``.
    """
    for attempt in range(3):
        m = ds.manifest()
        try:
            files = {e.path: ds.read_bytes(e.path) for e in m.tables.values()}
        except DatasetError:
            if attempt == 2:
                raise
            continue  # a writer committed and removed an old table file meanwhile: take the new manifest
        bad = [
            p for p, e in ((e.path, e) for e in m.tables.values()) if hashlib.sha256(files[p]).hexdigest() != e.sha256
        ]
        if bad:
            raise DatasetError(
                f"{ds.root}: table files {bad} differ from their checksums in the manifest; run 'choreo validate'"
            )
        break
    media: list[str] = []
    if with_media:
        tabs = ds.read_tables(["tracks", "c3d_files", "features", "skeletons"], manifest=m)
        media = sorted({str(p) for df in tabs.values() for p in df["path"].dropna() if ds.resolve(str(p)).is_file()})
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(MANIFEST_NAME, json.dumps(m.to_json(), indent=2) + "\n")
        z.writestr(CARD_NAME, ds.card_text(m))
        for rel, data in files.items():
            z.writestr(rel, data, compress_type=zipfile.ZIP_STORED)  # Parquet is compressed already
        for rel in media:
            z.write(ds.resolve(rel), rel, compress_type=zipfile.ZIP_STORED)
    return buf.getvalue()


def table_csv(ds: Dataset, table: str) -> bytes:
    return ds.read(table).to_csv(index=False).encode()


def release_zip(ds: Dataset, copy_media: bool = False) -> bytes:
    """The ChoreoNet release layout (JSON and CSV; with ``copy_media`` also the music and C3D files) as a zip."""
    from choreo.dataset.recipes.choreonet import export_release

    with tempfile.TemporaryDirectory(prefix="choreo-export-") as tmp:
        out = Path(tmp) / "release"
        export_release(ds, out, copy_media=copy_media)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for p in sorted(out.rglob("*")):
                if p.is_file():
                    z.write(p, p.relative_to(out).as_posix())
        return buf.getvalue()


def dance_json(ds: Dataset, choreography_id: str) -> bytes:
    """One dance's current revision: its record, and its steps with their beats."""
    row, steps = current_revision(ds, choreography_id)

    def plain(v):
        if isinstance(v, pd.Timestamp):
            return v.strftime("%Y-%m-%dT%H:%M:%S.%fZ")  # JSON's timestamps: ISO 8601, UTC
        return None if v is None or (not isinstance(v, str) and pd.isna(v)) else (v.item() if hasattr(v, "item") else v)

    doc = {k: plain(v) for k, v in row.items()}
    doc["steps"] = [
        {"position": int(r.position), "cau": str(r.cau), "start_beat": int(r.start_beat), "n_beats": int(r.n_beats)}
        for r in steps.itertuples()
    ]
    doc["movements"] = [s["cau"] for s in doc["steps"]]
    doc["durations"] = [s["n_beats"] for s in doc["steps"]]
    return (json.dumps(doc, indent=2) + "\n").encode()
