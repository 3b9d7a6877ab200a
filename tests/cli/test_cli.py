"""The choreo command: documented exit codes, messages naming the file, no tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from choreo.cli import EXIT_CONFLICT, EXIT_FINDINGS, EXIT_INPUT, EXIT_OK, main


def run(*args):
    p = subprocess.run([sys.executable, "-m", "choreo", *map(str, args)], capture_output=True, text=True)
    assert "Traceback" not in p.stderr
    return p


def test_demo_then_validate_clean(tmp_path):
    assert run("demo", tmp_path / "d").returncode == EXIT_OK
    p = run("validate", tmp_path / "d", "--strict")
    assert p.returncode == EXIT_OK and "0 errors, 0 warnings" in p.stdout


def test_validate_json_and_exit_codes(demo, capsys):
    t = demo.read("tracks")
    with demo.transaction("break") as txn:
        txn.write("tracks", t.assign(duration_s=5.0))  # shorter than the dances: errors
    assert main(["validate", str(demo.root), "--format", "json"]) == EXIT_FINDINGS
    findings = json.loads(capsys.readouterr().out)
    assert {"severity", "code", "table", "key", "message", "fix"} <= set(findings[0])
    assert any(f["code"] == "time.beyond_audio" and f["key"] == "DEMO_W_1" for f in findings)


def test_strict_fails_on_warnings(demo, capsys):
    with demo.transaction("warn") as txn:
        st = txn.read("steps")
        st.loc[(st["choreography_id"] == "DEMO_W_1") & (st["cau"] == "W-1-1"), "n_beats"] = 3
        cl = txn.read("clips")
        cl.loc[cl["cau"] == "W-1-1", "n_beats"] = 4
        txn.write("clips", cl)
    assert main(["validate", str(demo.root)]) == EXIT_OK
    assert main(["validate", str(demo.root), "--strict"]) == EXIT_FINDINGS


@pytest.mark.parametrize(
    "args, match",
    [
        (["validate", "{tmp}/nope"], "no such dataset directory"),
        (["validate", "{tmp}"], "no dataset manifest here"),
        (["import-choreonet", "{tmp}/nope", "{tmp}/out"], "no such directory"),
        (["export-choreonet", "{tmp}/nope", "{tmp}/out"], "no such dataset directory"),
        (["validate"], "needs a dataset directory"),
    ],
)
def test_unusable_input_exits_2(tmp_path, args, match):
    p = run(*[a.format(tmp=tmp_path) for a in args])
    assert p.returncode == EXIT_INPUT
    assert match in p.stderr


def test_bad_usage_exits_2(tmp_path):
    assert run("validate", tmp_path, "--format", "xml").returncode == EXIT_INPUT


def test_non_parquet_table_exits_2(demo):
    path = demo.table_path("steps")
    path.chmod(0o644)
    path.write_bytes(b"PAR1 garbage")
    p = run("validate", demo.root)
    assert p.returncode == EXIT_INPUT and "steps" in p.stderr and "not a readable Parquet file" in p.stderr


def test_locked_dataset_is_a_conflict(demo, monkeypatch):
    from filelock import FileLock

    import choreo.dataset.store as store

    monkeypatch.setattr(store, "LOCK_TIMEOUT_S", 0.2)
    with FileLock(str(demo.root / store.LOCK_NAME)):
        from choreo.dataset.choreography import StepSpec, save_revision

        with pytest.raises(store.ConflictError, match="lock"):
            save_revision(demo, "DEMO_W_1", 1, [StepSpec("NIL", 1)], "x")
    assert EXIT_CONFLICT == 3


def test_export_refuses_non_empty_target(demo, tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("mine")
    p = run("export-choreonet", demo.root, tmp_path / "out")
    assert p.returncode == EXIT_INPUT and "not an empty directory" in p.stderr
    assert (tmp_path / "out" / "keep.txt").read_text() == "mine"
