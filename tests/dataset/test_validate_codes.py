"""One case per finding code: a mutation of the demo dataset that must produce it."""

from __future__ import annotations

import json
import os

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from choreo.dataset.records import DanceType
from choreo.dataset.store import Dataset, sha256_file
from choreo.dataset.validate import CODES, validate


def edit(ds: Dataset, table: str, fn) -> None:
    with ds.transaction(f"test: edit {table}") as txn:
        txn.write(table, fn(txn.read(table).copy()))


def restep(df: pd.DataFrame) -> pd.DataFrame:
    """Recompute start beats after changing beat counts (keeps steps contiguous)."""
    df = df.sort_values(["choreography_id", "revision", "position"]).copy()
    df["start_beat"] = df.groupby(["choreography_id", "revision"])["n_beats"].cumsum() - df["n_beats"]
    return df


def row_where(df, **kw):
    mask = np.ones(len(df), bool)
    for k, v in kw.items():
        mask &= (df[k] == v).to_numpy()
    return mask


def copy_dance(ds: Dataset, new_id: str, annotator: str, end_scale: float = 1.0, src: str = "DEMO_W_1") -> None:
    with ds.transaction("copy dance") as txn:
        ch, st = txn.read("choreographies"), txn.read("steps")
        c = ch[ch["choreography_id"] == src].copy()
        c["choreography_id"], c["name"], c["annotator"] = new_id, new_id, annotator
        c["end_s"] = c["start_s"] + (c["end_s"] - c["start_s"]) * end_scale
        s = st[st["choreography_id"] == src].copy()
        s["choreography_id"] = new_id
        txn.write("choreographies", pd.concat([ch, c]))
        txn.write("steps", pd.concat([st, s]))


def force_table(ds: Dataset, table: str, df: pd.DataFrame) -> None:
    """Write a table file behind the toolkit's back (as a hand edit would), fixing the manifest."""
    path = ds.table_path(table)
    path.chmod(0o644)
    pq.write_table(pa.Table.from_pandas(df, preserve_index=False), path)
    m = json.loads(ds.manifest_path.read_text())
    m["tables"][table].update(sha256=sha256_file(path), rows=len(df), bytes=path.stat().st_size)
    ds.manifest_path.write_text(json.dumps(m))


def set_cell(table, col, value, **where):
    def fn(df):
        df.loc[row_where(df, **where), col] = value
        return df

    return lambda ds: edit(ds, table, fn)


def manifest_field(table, field, value):
    def apply(ds):
        m = json.loads(ds.manifest_path.read_text())
        m["tables"][table][field] = value
        ds.manifest_path.write_text(json.dumps(m))

    return apply


def add_rows(table, **changes):
    def fn(df):
        extra = df.iloc[[0]].copy()
        for k, v in changes.items():
            extra[k] = v
        return pd.concat([df, extra])

    return lambda ds: edit(ds, table, fn)


def three_waltzes_then(mutation):
    def apply(ds):
        copy_dance(ds, "W_COPY_1", "a")
        copy_dance(ds, "W_COPY_2", "b")
        mutation(ds)

    return apply


def audio_path(ds):
    t = ds.read("tracks")
    return ds.resolve(t.loc[t["track_id"] == "demo-waltz", "path"].iloc[0])


def overwrite_audio(data: bytes):
    def apply(ds):
        p = audio_path(ds)
        p.chmod(0o644)
        p.write_bytes(data)

    return apply


def flip_byte(data: bytes) -> bytes:
    """The same bytes with one sample byte in the middle changed (the length stays)."""
    i = len(data) // 2
    return data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1 :]


def _cut_c3d(ds):
    p = ds.resolve(ds.read("c3d_files")["path"].iloc[0])
    data = p.read_bytes()
    p.chmod(0o644)
    p.write_bytes(data[: len(data) // 2])


def created_at_as_text(ds: Dataset, first: str) -> pd.DataFrame:
    """choreographies as a file of an earlier version holds them (created_at as ISO text), the first row's ``first``."""
    df = ds.read("choreographies")
    df["created_at"] = df["created_at"].dt.strftime("%Y-%m-%dT%H:%M:%S.%fZ").astype(object)
    df.loc[0, "created_at"] = first
    return df


def symlink_out(ds):
    (ds.root / "audio" / "link").symlink_to("/etc")
    set_cell("tracks", "path", "audio/link/hostname", track_id="demo-waltz")(ds)


def no_motion(ds):
    set_cell("c3d_files", "sha256", None, c3d_id="demo-W")(ds)
    set_cell("c3d_files", "path", None, c3d_id="demo-W")(ds)


CASES = {
    "manifest.checksum": manifest_field("steps", "sha256", "0" * 64),
    "manifest.rows": manifest_field("steps", "rows", 3),
    "schema.enum": lambda ds: force_table(ds, "choreographies", ds.read("choreographies").assign(status="finished")),
    "schema.column_missing": lambda ds: force_table(ds, "steps", ds.read("steps").drop(columns=["n_beats"])),
    "schema.type": lambda ds: force_table(ds, "steps", ds.read("steps").astype({"n_beats": "string"})),
    "schema.format": lambda ds: force_table(ds, "choreographies", created_at_as_text(ds, "2024-02-30T10:00:00Z")),
    "key.duplicate": add_rows("caus"),
    "dup.cau_clips": add_rows("clips", clip_id="W-0-1@again", n_beats=12),
    "dup.clip_range": add_rows("clips", clip_id="copy", cau="W-1-1"),
    "dup.dance_sequence": lambda ds: copy_dance(ds, "W_COPY", "someone else"),
    "dup.dance_same_track": lambda ds: copy_dance(ds, "W_COPY", "demo"),
    "empty.cell": set_cell("clips", "n_beats", None, cau="W-1-1"),
    "ref.track": set_cell("choreographies", "track_id", "nope", choreography_id="DEMO_W_1"),
    "ref.dance_type": set_cell("choreographies", "dance_type", "C", choreography_id="DEMO_W_1"),
    "ref.dance_type_unknown": set_cell("tracks", "dance_type", "gBR", track_id="demo-waltz"),  # declared nowhere
    "ref.no_steps": lambda ds: edit(ds, "steps", lambda df: df[df["choreography_id"] != "DEMO_C_1"]),
    "ref.steps_orphan": add_rows("steps", choreography_id="GHOST"),
    "ref.cau": set_cell("steps", "cau", "W-99-1", choreography_id="DEMO_W_1", position=4),
    "ref.cau_type": set_cell("steps", "cau", "C-1-1", choreography_id="DEMO_W_1", position=4),
    "ref.clip_cau": set_cell("clips", "cau", "W-77-1", cau="W-1-1"),
    "ref.clip_c3d": set_cell("clips", "c3d_id", "nope", cau="W-1-1"),
    "ref.beats_track": add_rows("beats", track_id="ghost"),
    "clip.range": set_cell("clips", "end_frame", 1e6, cau="W-1-1"),
    "clip.special": add_rows("clips", clip_id="NIL@demo-W", cau="NIL", start_frame=0.0, end_frame=10.0, n_beats=1),
    "clip.overlap": set_cell("clips", "start_frame", 100.0, cau="W-1-1"),
    "clip.half_rate": set_cell("clips", "release_half_start_frame", 5.0, cau="W-1-1"),
    "clip.frame_rate": set_cell("clips", "frame_rate_hz", 100.0, cau="W-1-1"),
    "time.position": set_cell("steps", "position", 40, choreography_id="DEMO_W_1", position=4),
    "time.first_beat": lambda ds: edit(
        ds,
        "steps",
        lambda df: df.assign(start_beat=df["start_beat"] + (df["choreography_id"] == "DEMO_W_1").astype(int)),
    ),
    "time.gap": set_cell("steps", "start_beat", 13, choreography_id="DEMO_W_1", position=5),
    "time.overlap": set_cell("steps", "start_beat", 9, choreography_id="DEMO_W_1", position=5),
    "time.nil_beats": lambda ds: edit(
        ds,
        "steps",
        lambda df: restep(df.assign(n_beats=np.where((df["cau"] == "NIL") & (df["position"] == 0), 2, df["n_beats"]))),
    ),
    "time.span": set_cell("choreographies", "end_s", 0.1, choreography_id="DEMO_W_1"),
    "time.beyond_audio": set_cell("choreographies", "end_s", 100.0, choreography_id="DEMO_W_1"),
    "time.tempo": three_waltzes_then(lambda ds: copy_dance(ds, "W_FAST", "c", end_scale=0.5)),
    "time.grid_order": set_cell("beats", "beat_index", 7, track_id="demo-waltz", beat_index=8),
    "time.grid_beyond_audio": set_cell("beats", "time_s", 999.0, track_id="demo-waltz", beat_index=59),
    "time.grid_budget": lambda ds: copy_dance(ds, "W_HALF", "c", end_scale=0.5),
    "agree.step_beats": lambda ds: edit(
        ds, "steps", lambda df: restep(df.assign(n_beats=np.where(df["cau"] == "W-1-1", 4, df["n_beats"])))
    ),
    "agree.library_beats": set_cell("caus", "n_beats", 4, cau="W-1-1"),
    "agree.clip_tempo": three_waltzes_then(set_cell("clips", "end_frame", 200.0, cau="W-0-1")),
    "coverage.no_motion": no_motion,
    "coverage.declared_no_motion": set_cell("steps", "cau", "HOLD", choreography_id="DEMO_W_1", position=0),
    "coverage.unused": add_rows("caus", cau="W-9-9", figure=9, variant=9),
    "file.path": symlink_out,
    "file.missing": lambda ds: edit(
        ds,
        "c3d_files",
        lambda df: df.assign(
            path=np.where(df["c3d_id"] == "demo-W", None, df["path"]),
            sha256=np.where(df["c3d_id"] == "demo-W", None, df["sha256"]),
        ),
    ),
    "file.deleted": lambda ds: ds.resolve(ds.read("c3d_files")["path"].iloc[0]).unlink(),
    "file.not_regular": lambda ds: (audio_path(ds).unlink(), os.mkfifo(audio_path(ds))),
    "file.c3d_unreadable": lambda ds: _cut_c3d(ds),
    "file.c3d_mismatch": set_cell("c3d_files", "n_frames", 7, c3d_id="demo-W"),
    "file.checksum": lambda ds: overwrite_audio(flip_byte(audio_path(ds).read_bytes()))(ds),
    "file.audio_unreadable": overwrite_audio(b"this is not audio at all" * 100),
    "file.audio_length": set_cell("tracks", "duration_s", 10.0, track_id="demo-waltz"),
    "file.audio_short": set_cell("tracks", "duration_s", 5.0, track_id="demo-waltz"),
    "align.start_offset": lambda ds: edit(
        ds,
        "choreographies",
        lambda df: df.assign(
            start_s=df["start_s"] + np.where(df["choreography_id"] == "DEMO_W_1", 0.25, 0.0),
            end_s=df["end_s"] + np.where(df["choreography_id"] == "DEMO_W_1", 0.25, 0.0),
        ),
    ),
    "align.start_off_grid": lambda ds: edit(
        ds,
        "choreographies",
        lambda df: df.assign(
            start_s=np.where(df["choreography_id"] == "DEMO_W_1", 0.0, df["start_s"]),
            end_s=np.where(df["choreography_id"] == "DEMO_W_1", 14.0, df["end_s"]),
        ),
    ),
    "align.beyond_grid": lambda ds: edit(
        ds, "beats", lambda df: df[~((df["track_id"] == "demo-waltz") & (df["beat_index"] >= 30))]
    ),
}
# Covered by the real release (a truncated MP3 is not easy to fake honestly): file.audio_truncated, and
# file.audio_stream_size in tests/dataset/test_media.py.
REAL_ONLY = {"file.audio_truncated", "file.audio_stream_size"}
SCHEMA_ONLY = {c for c in CODES if c.startswith("schema.") and c not in CASES}


def test_every_code_has_a_case():
    assert set(CODES) - set(CASES) - REAL_ONLY - SCHEMA_ONLY == set()


def test_demo_is_clean(demo):
    assert validate(demo).findings == []


@pytest.mark.parametrize("code", sorted(CASES))
def test_code(demo, code):
    CASES[code](demo)
    report = validate(demo)
    hits = [f for f in report.findings if f.code == code]
    assert hits, f"expected {code}, got {[f.code for f in report.findings]}"
    f = hits[0]
    assert f.severity == CODES[code][0]
    assert f.key and f.table and f.message
    assert report.exit_code(strict=True) == (
        1 if any(x.severity in ("error", "warning") for x in report.findings) else 0
    )
    assert report.exit_code() == (1 if any(x.severity == "error" for x in report.findings) else 0)


def test_a_declared_dance_type_is_no_finding(demo):
    """The same code as the ref.dance_type_unknown case, declared in the manifest: clean again."""
    CASES["ref.dance_type_unknown"](demo)
    hits = [f for f in validate(demo).findings if f.code == "ref.dance_type_unknown"]
    assert [(f.table, f.key) for f in hits] == [("tracks", "demo-waltz")] and "'gBR'" in hits[0].message
    assert "choreo dance-type add" in hits[0].fix
    demo.declare_dance_type(DanceType(code="gBR", name="Break", beats_per_bar=4, min_bpm=80.0, max_bpm=130.0))
    edit(
        demo,
        "choreographies",
        lambda df: df.assign(dance_type=np.where(df["track_id"] == "demo-waltz", "gBR", df["dance_type"])),
    )
    codes = {f.code for f in validate(demo).findings}
    assert "ref.dance_type_unknown" not in codes and "ref.dance_type" not in codes
    # the waltz CAUs of the dance now belong to another type than the dance: the type check still works
    assert "ref.cau_type" in codes
