"""Tampering with a dataset the way an attacker or a damaged disk would: bypassing the store's checks."""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import Callable

import pandas as pd
import pyarrow.parquet as pq

from choreo.dataset.schema import to_arrow
from choreo.dataset.store import Dataset


def tamper_table(ds: Dataset, table: str, edit: Callable[[pd.DataFrame], pd.DataFrame]) -> None:
    """Rewrite one table file and the manifest entry without any schema check."""
    m = json.loads(ds.manifest_path.read_text())
    entry = m["tables"][table]
    df = edit(pq.read_table(ds.root / entry["path"]).to_pandas())
    buf = io.BytesIO()
    pq.write_table(to_arrow(table, df), buf)
    data = buf.getvalue()
    digest = hashlib.sha256(data).hexdigest()
    rel = f"tables/{table}.{digest[:16]}.parquet"
    (ds.root / rel).write_bytes(data)
    m["tables"][table] = {"path": rel, "rows": len(df), "sha256": digest, "bytes": len(data)}
    ds.manifest_path.write_text(json.dumps(m, indent=2))


def files_under(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}
