"""Timestamps are timestamps and lists are lists, in the files and for other tools; files of
earlier versions (ISO text, '; '-joined text) still read, and are written in the new types."""

import hashlib
import io
import json
from datetime import datetime, timezone

import duckdb
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from choreo.dataset.choreography import StepSpec, save_revision
from choreo.dataset.records import Skeleton
from choreo.dataset.schema import check_table, frame_from_records
from choreo.dataset.store import Dataset
from choreo.dataset.validate import validate


def _write_raw(ds: Dataset, table: str, tab: pa.Table) -> None:
    """Put a table file into the manifest as an earlier toolkit version would have written it."""
    buf = io.BytesIO()
    pq.write_table(tab, buf)
    data = buf.getvalue()
    digest = hashlib.sha256(data).hexdigest()
    rel = f"tables/{table}.{digest[:16]}.parquet"
    (ds.root / rel).write_bytes(data)
    m = json.loads(ds.manifest_path.read_text())
    m["tables"][table] = {"path": rel, "rows": tab.num_rows, "sha256": digest, "bytes": len(data)}
    ds.manifest_path.write_text(json.dumps(m, indent=2))


def _as_text_created_at(ds: Dataset, values=None) -> pa.Table:
    tab = pq.read_table(ds.table_path("choreographies"))
    i = tab.schema.get_field_index("created_at")
    text = values or [t.strftime("%Y-%m-%dT%H:%M:%S.%fZ") for t in tab.column("created_at").to_pylist()]
    return tab.set_column(i, pa.field("created_at", pa.string(), nullable=False), pa.array(text, pa.string()))


def test_created_at_is_a_utc_timestamp_in_the_file_and_for_duckdb(demo):
    save_revision(demo, "DEMO_W_1", 1, [StepSpec("NIL", 1), StepSpec("W-0-1", 6)], "alice")
    path = demo.table_path("choreographies")
    assert pq.read_schema(path).field("created_at").type == pa.timestamp("us", tz="UTC")
    ch = demo.read("choreographies")
    assert str(ch["created_at"].dtype) == "datetime64[us, UTC]"
    newest = ch.sort_values("created_at").iloc[-1]
    assert (newest["annotator"], int(newest["revision"])) == ("alice", 2)
    assert abs((datetime.now(timezone.utc) - newest["created_at"]).total_seconds()) < 60
    kind = duckdb.sql(f"SELECT typeof(created_at) FROM '{path}' LIMIT 1").fetchall()[0][0]
    assert kind == "TIMESTAMP WITH TIME ZONE"


def test_a_file_with_text_timestamps_reads_validates_and_is_rewritten_typed(demo):
    before = demo.read("choreographies")["created_at"].tolist()
    _write_raw(demo, "choreographies", _as_text_created_at(demo))
    assert pq.read_schema(demo.table_path("choreographies")).field("created_at").type == pa.string()
    assert demo.read("choreographies")["created_at"].tolist() == before
    assert not [f for f in validate(demo, check_files=False).findings if f.severity == "error"]
    save_revision(demo, "DEMO_W_1", 1, [StepSpec("NIL", 1), StepSpec("W-0-1", 6)], "alice")
    assert pq.read_schema(demo.table_path("choreographies")).field("created_at").type == pa.timestamp("us", tz="UTC")


def test_text_that_is_no_timestamp_is_a_schema_finding_naming_the_record(demo):
    n = demo.manifest().tables["choreographies"].rows
    _write_raw(demo, "choreographies", _as_text_created_at(demo, ["yesterday"] + ["2026-01-31T12:00:00Z"] * (n - 1)))
    found = [f for f in validate(demo, check_files=False).findings if f.code == "schema.type"]
    assert len(found) == 1 and found[0].table == "choreographies" and found[0].key == "DEMO_W_1/1"
    assert (
        "created_at" in found[0].message and "timestamp (UTC)" in found[0].message and "'yesterday'" in found[0].message
    )


def _skeleton(unsolved):
    return Skeleton(
        c3d_id="22",
        settings_hash="0" * 16,
        c3d_sha256="a" * 64,
        solver="plug-in-gait/1",
        path="skeleton/x.npz",
        subject=None,
        frame_rate_hz=100.0,
        n_frames=10,
        n_joints=20,
        solved_share=0.9,
        fk_mean_error_mm=1.0,
        fk_p95_error_mm=2.0,
        unsolved=unsolved,
        created_at="2026-01-31T12:00:00Z",
    )


def test_unsolved_is_a_list_column(demo):
    df = frame_from_records(
        "skeletons",
        [_skeleton(["RWrist: not solved, markers ['RFIN'] are absent", "RHand: not solved"]), _skeleton(None)],
    )
    with demo.transaction("skeletons") as txn:
        txn.write("skeletons", df)
    got = demo.read("skeletons")
    assert got["unsolved"].tolist() == [["RWrist: not solved, markers ['RFIN'] are absent", "RHand: not solved"], None]
    kind = pq.read_schema(demo.table_path("skeletons")).field("unsolved").type
    assert pa.types.is_list(kind) and kind.value_type == pa.string()
    n = duckdb.sql(f"SELECT len(unsolved) FROM '{demo.table_path('skeletons')}' WHERE unsolved IS NOT NULL").fetchall()
    assert n == [(2,)]


def test_unsolved_as_joined_text_reads_as_a_list(demo):
    with demo.transaction("skeletons") as txn:
        txn.write(
            "skeletons", frame_from_records("skeletons", [_skeleton(["a: not solved", "b: solved in 50.0% of frames"])])
        )
    tab = pq.read_table(demo.table_path("skeletons"))
    i = tab.schema.get_field_index("unsolved")
    _write_raw(
        demo,
        "skeletons",
        tab.set_column(i, pa.field("unsolved", pa.string()), pa.array(["a: not solved; b: solved in 50.0% of frames"])),
    )
    assert demo.read("skeletons")["unsolved"].tolist() == [["a: not solved", "b: solved in 50.0% of frames"]]


def test_a_text_cell_in_a_list_column_is_refused_on_write():
    df = frame_from_records("skeletons", [_skeleton(["x"])])
    df["unsolved"] = pd.Series(["x; y"], dtype=object)
    found = check_table("skeletons", df, "t")
    assert [(f.code, f.key) for f in found] == [("schema.type", "22/0000000000000000")]
    assert "list of strings" in found[0].message
