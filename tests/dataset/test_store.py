import multiprocessing as mp
import signal
import subprocess
import sys
import time

import pytest

from choreo.dataset.choreography import (
    StepSpec,
    create_choreography,
    history,
    latest,
    restore_revision,
    save_revision,
    steps_of,
)
from choreo.dataset.store import ConflictError, Dataset, DatasetError, InvalidTableError
from choreo.dataset.validate import validate

SPECS = [StepSpec("NIL", 1), StepSpec("W-0-1", 6), StepSpec("W-1-1", 3)]


def test_create_then_open_empty(tmp_path):
    ds = Dataset.create(tmp_path / "ds")
    m = Dataset.open(tmp_path / "ds").manifest()
    from choreo.dataset.records import TABLES

    assert m.revision == 0 and set(m.tables) == set(TABLES)
    assert all(e.rows == 0 for e in m.tables.values())
    assert validate(ds).findings == []


def test_invalid_write_is_refused_and_nothing_written(demo):
    before = demo.manifest()
    files = sorted(p.name for p in (demo.root / "tables").iterdir())
    tracks = demo.read("tracks")
    tracks.loc[0, "dance_type"] = (
        "hip hop"  # not a dance type code at all (declared or not is the validator's question)
    )
    with pytest.raises(InvalidTableError, match="dance_type.*must match"):
        with demo.transaction("bad") as txn:
            txn.write("tracks", tracks)
    assert demo.manifest().to_json() == before.to_json()
    assert sorted(p.name for p in (demo.root / "tables").iterdir()) == files


def test_stale_dataset_revision_conflicts(demo):
    rev = demo.manifest().revision
    with demo.transaction("first", expected_revision=rev) as txn:
        txn.write("tracks", txn.read("tracks").assign(title="renamed"))
    with pytest.raises(ConflictError, match=f"revision {rev + 1}.*made on revision {rev}"):
        with demo.transaction("second", expected_revision=rev) as txn:
            txn.write("tracks", txn.read("tracks"))


def test_revisions_append_and_history_is_kept(demo):
    r2 = save_revision(demo, "DEMO_W_1", 1, SPECS, "alice", status="draft", comment="shorter", end_s=12.5)
    assert r2 == 2
    r3 = restore_revision(demo, "DEMO_W_1", 2, 1, "bob")
    h = history(demo, "DEMO_W_1")
    assert h["revision"].tolist() == [1, 2, 3]
    assert h["annotator"].tolist() == ["demo", "alice", "bob"]
    st = demo.read("steps")
    assert steps_of(st, "DEMO_W_1", 2)["cau"].tolist() == ["NIL", "W-0-1", "W-1-1"]
    assert steps_of(st, "DEMO_W_1", r3)["cau"].tolist() == steps_of(st, "DEMO_W_1", 1)["cau"].tolist()
    assert latest(demo.read("choreographies")).set_index("choreography_id").loc["DEMO_W_1", "revision"] == 3
    end = history(demo, "DEMO_W_1").set_index("revision")["end_s"]
    assert end[3] == end[1]  # the restored steps end where they did, not where revision 2's ended


def test_stale_choreography_save_conflicts_and_names_the_other_writer(demo):
    save_revision(demo, "DEMO_W_1", 1, SPECS, "alice")
    before = demo.manifest().revision
    with pytest.raises(ConflictError, match="revision 2 was saved by alice.*while you edited revision 1"):
        save_revision(demo, "DEMO_W_1", 1, SPECS[:1], "bob")
    assert demo.manifest().revision == before


def test_status_workflow(demo):
    with pytest.raises(DatasetError, match="cannot go from 'approved' to 'submitted'"):
        save_revision(demo, "DEMO_W_1", 1, SPECS, "alice", status="submitted")
    r = save_revision(demo, "DEMO_W_1", 1, SPECS, "alice", status="draft")
    r = save_revision(demo, "DEMO_W_1", r, SPECS, "alice", status="submitted")
    r = save_revision(demo, "DEMO_W_1", r, SPECS, "reviewer", status="draft", comment="sent back: bar 3 is off")
    assert history(demo, "DEMO_W_1")["status"].tolist() == ["approved", "draft", "submitted", "draft"]


def test_create_choreography(demo):
    create_choreography(demo, "NEW_1", "NEW_1", "demo-waltz", "carol", SPECS, start_s=0.5)
    with pytest.raises(ConflictError, match="already exists"):
        create_choreography(demo, "NEW_1", "NEW_1", "demo-waltz", "carol", SPECS, start_s=0.5)
    with pytest.raises(DatasetError, match="track 'nope' does not exist"):
        create_choreography(demo, "NEW_2", "NEW_2", "nope", "carol", SPECS, start_s=0.5)


def test_resolve_refuses_paths_outside(demo):
    for bad in ["../../etc/passwd", "/etc/passwd", "a/../../x", "C:\\x", "a\\b"]:
        with pytest.raises(DatasetError, match="inside the dataset|escapes"):
            demo.resolve(bad)


def test_non_parquet_table_is_unusable(demo):
    path = demo.table_path("steps")
    path.chmod(0o644)
    path.write_text("not parquet")
    with pytest.raises(DatasetError, match=r"steps.*not a readable Parquet file"):
        demo.read("steps")


@pytest.mark.parametrize(
    "text, match",
    [("{", "not valid JSON"), ('{"format_version": 1}', "breaks schemas/manifest.schema.json"), ("", "not valid JSON")],
)
def test_bad_manifest_is_unusable(demo, text, match):
    (demo.root / "dataset.json").write_text(text)
    with pytest.raises(DatasetError, match=match):
        Dataset.open(demo.root)


# -- two writers, one choreography -------------------------------------------------


def _writer(root: str, who: str, n: int, results) -> None:
    ds = Dataset(root)
    saved = conflicts = 0
    while saved < n:
        base = int(latest(ds.read("choreographies")).set_index("choreography_id").loc["DEMO_W_1", "revision"])
        time.sleep(0.05)  # the editing time in which the other writer can save first
        try:
            save_revision(ds, "DEMO_W_1", base, [StepSpec("NIL", 1)] * (saved + 1), who, comment=f"{who} {saved}")
            saved += 1
        except ConflictError:
            conflicts += 1
    results.put((who, saved, conflicts))


def test_two_processes_never_lose_an_update(demo):
    ctx = mp.get_context("spawn")
    results = ctx.Queue()
    procs = [ctx.Process(target=_writer, args=(str(demo.root), w, 5, results)) for w in ("alice", "bob")]
    for p in procs:
        p.start()
    out = [results.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(10)
    assert {w for w, _, _ in out} == {"alice", "bob"}
    h = history(demo, "DEMO_W_1")
    assert h["revision"].tolist() == list(range(1, 12))  # 1 + 5 + 5: every save landed, none overwritten
    assert sorted(h["comment"].dropna().tolist()[1:]) == sorted(
        [f"{w} {i}" for w in ("alice", "bob") for i in range(5)]
    )
    assert sum(c for _, _, c in out) >= 1  # they really did collide


# -- a writer killed mid-write -----------------------------------------------------

KILL_SCRIPT = """
import sys
from choreo.dataset.store import Dataset
from choreo.dataset.choreography import StepSpec, save_revision, latest
ds = Dataset(sys.argv[1])
print("ready", flush=True)
while True:
    base = int(latest(ds.read("choreographies")).set_index("choreography_id").loc["DEMO_W_1", "revision"])
    save_revision(ds, "DEMO_W_1", base, [StepSpec("NIL", 1)] * 2000, "writer")
"""


@pytest.mark.parametrize("delay_s", [0.05, 0.17, 0.31, 0.6, 1.1])
def test_writer_killed_mid_write_leaves_a_valid_dataset(demo, delay_s):
    p = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(demo.root)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(delay_s)
    p.send_signal(signal.SIGKILL)
    p.wait()
    ds = Dataset.open(demo.root)
    report = validate(ds, check_files=False)
    assert [f for f in report.findings if f.severity == "error"] == []
    h = history(ds, "DEMO_W_1")
    assert h["revision"].tolist() == list(range(1, len(h) + 1))
    # the lock of a killed writer does not block the next one
    save_revision(ds, "DEMO_W_1", len(h), SPECS, "next")
