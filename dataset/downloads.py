"""What the Export page hands out as downloads: the tables, the release layout, one dance (bytes, built in memory).

Release exports go through :func:`dataset.recipes.choreonet.export_release` into
a private temporary directory outside the dataset, which is zipped and removed.
"""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from pathlib import Path

import pandas as pd

from dataset.choreography import current_revision
from dataset.store import Dataset


def tables_zip(ds: Dataset) -> bytes:
    """Every table as Parquet plus the manifest, one consistent snapshot."""
    m = ds.manifest()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("dataset.json", json.dumps(m.to_json(), indent=2) + "\n")
        for name, df in ds.read_tables(manifest=m).items():
            out = io.BytesIO()
            df.to_parquet(out, index=False)
            z.writestr(f"tables/{name}.parquet", out.getvalue())
    return buf.getvalue()


def table_csv(ds: Dataset, table: str) -> bytes:
    return ds.read(table).to_csv(index=False).encode()


def release_zip(ds: Dataset, copy_media: bool = False) -> bytes:
    """The ChoreoNet release layout (JSON and CSV; with ``copy_media`` also the music and C3D files) as a zip."""
    from dataset.recipes.choreonet import export_release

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
        return None if v is None or (not isinstance(v, str) and pd.isna(v)) else (v.item() if hasattr(v, "item") else v)

    doc = {k: plain(v) for k, v in row.items()}
    doc["steps"] = [{"position": int(r.position), "cau": str(r.cau), "start_beat": int(r.start_beat), "n_beats": int(r.n_beats)} for r in steps.itertuples()]
    doc["movements"] = [s["cau"] for s in doc["steps"]]
    doc["durations"] = [s["n_beats"] for s in doc["steps"]]
    return (json.dumps(doc, indent=2) + "\n").encode()
