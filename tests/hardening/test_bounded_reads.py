"""A small table file that expands to millions of rows is not decoded: validate and reads stay bounded."""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import resource

import numpy as np
import pyarrow.parquet as pq

import choreo.dataset.store as store
from choreo.cli import main

N_ROWS = 4_000_000  # under MAX_TABLE_ROWS: refused for disagreeing with the manifest, not for its size


def _write_bomb(root: str, n_rows: int, claim_rows: bool) -> None:
    """Replace the steps table by ``n_rows`` copies of its first row (a few hundred kB compressed)."""
    from choreo.dataset.store import Dataset

    ds = Dataset.open(root)
    m = json.loads(ds.manifest_path.read_text())
    entry = m["tables"]["steps"]
    tab = pq.read_table(ds.root / entry["path"])
    bomb = tab.take(np.zeros(n_rows, dtype=np.int64))
    path = ds.root / "tables" / "steps.0000000000b0b000.parquet"
    pq.write_table(bomb, path, compression="zstd")
    data = path.read_bytes()
    m["tables"]["steps"] = {
        "path": "tables/steps.0000000000b0b000.parquet",
        "rows": n_rows if claim_rows else entry["rows"],
        "sha256": hashlib.sha256(data).hexdigest(),
        "bytes": len(data),
    }
    ds.manifest_path.write_text(json.dumps(m))


def _bomb(root, n_rows: int, claim_rows: bool) -> int:
    # built in a child so that this process's peak memory measures validate alone
    p = mp.get_context("fork").Process(target=_write_bomb, args=(str(root), n_rows, claim_rows))
    p.start()
    p.join(120)
    assert p.exitcode == 0
    return (root / "tables" / "steps.0000000000b0b000.parquet").stat().st_size


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def test_rows_beyond_the_manifest_are_reported_without_decoding(demo, capsys):
    size = _bomb(demo.root, N_ROWS, claim_rows=False)
    assert size < 2_000_000
    before = _peak_mb()
    rc = main(["validate", str(demo.root)])
    grew = _peak_mb() - before
    out = capsys.readouterr().out
    with capsys.disabled():
        print(
            f"\nbounded read: steps file of {size / 1e3:.0f} kB holding {N_ROWS} rows; validate exit {rc}, peak "
            f"memory grew {grew:.0f} MB"
        )
    assert rc == 1
    assert "manifest.rows" in out and f"file has {N_ROWS} rows, the manifest says" in out
    assert grew < 150  # decoding the table would take over 1 GB
    # the other readers refuse it too, with exit 2 and a message
    assert main(["export-choreonet", str(demo.root), str(demo.root.parent / "out")]) == 2
    assert f"holds {N_ROWS} rows but the manifest says" in capsys.readouterr().err


def test_a_table_over_the_row_limit_is_refused_even_when_the_manifest_agrees(demo, capsys):
    n = store.MAX_TABLE_ROWS + 1
    _bomb(demo.root, n, claim_rows=True)
    before = _peak_mb()
    assert main(["validate", str(demo.root)]) == 2
    assert _peak_mb() - before < 150
    assert f"claims {n} rows, over the limit of {store.MAX_TABLE_ROWS}" in capsys.readouterr().err
