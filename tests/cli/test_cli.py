"""The choreo command: documented exit codes, messages naming the file, no tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from choreo.cli import EXIT_CLOSED_PIPE, EXIT_CONFLICT, EXIT_FINDINGS, EXIT_INPUT, EXIT_OK, main


def run(*args):
    p = subprocess.run([sys.executable, "-m", "choreo", *map(str, args)], capture_output=True, text=True)
    assert "Traceback" not in p.stderr
    return p


@pytest.mark.slow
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


@pytest.mark.slow
def test_export_refuses_non_empty_target(demo, tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("mine")
    p = run("export-choreonet", demo.root, tmp_path / "out")
    assert p.returncode == EXIT_INPUT and "not an empty directory" in p.stderr
    assert (tmp_path / "out" / "keep.txt").read_text() == "mine"


@pytest.mark.parametrize(
    "args, says",
    [
        (
            ["export-beats", "{ds}", "demo-waltz", "-o", "{tmp}/afile/x.txt"],
            "afile: is a file, where a folder is needed",
        ),
        (["export-steps", "{ds}", "DEMO_W_1", "-o", "{tmp}/afile/d.eaf"], "afile: is a file, where a folder is needed"),
        (["demo", "{tmp}/afile"], "afile: is a file, where a folder is needed"),
        (["export-beats", "{ds}", "demo-waltz", "-o", "{tmp}/folder.txt"], "folder.txt: is a folder; give a file name"),
        (["export-steps", "{ds}", "DEMO_W_1", "-o", "{tmp}/folder.eaf"], "folder.eaf: is a folder; give a file name"),
        (["features", "{ds}", "--beats-per-bar", "W=1"], "--beats-per-bar: cannot use '1' for dance type W"),
    ],
)
def test_an_output_that_cannot_be_written_exits_2_naming_it(demo, tmp_path, capsys, args, says):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "folder.txt").mkdir()
    (tmp_path / "folder.eaf").mkdir()
    before = sorted(p.name for p in tmp_path.rglob("*"))
    assert main([a.format(ds=demo.root, tmp=tmp_path) for a in args]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert says in err and "internal error" not in err and ".tmp" not in err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing beside it, no temporary file left


def test_elan_export_leaves_only_the_file_and_a_non_xml_one_is_refused_by_name(demo, tmp_path, capsys):
    out = tmp_path / "eaf" / "d.eaf"
    for _ in range(2):  # the second over the first
        assert main(["export-steps", str(demo.root), "DEMO_W_1", "-o", str(out)]) == EXIT_OK
    assert [p.name for p in out.parent.iterdir()] == ["d.eaf"]
    bad = tmp_path / "notes.eaf"
    bad.write_text("these are my notes, not ELAN")
    assert main(["import-steps", str(demo.root), "DEMO_W_1", str(bad), "--annotator", "Bo"]) == EXIT_INPUT
    assert f"{bad}: not a readable ELAN file" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args",
    [
        ["validate", "{ds}"],
        ["validate", "{ds}", "--format", "json"],
        ["grid", "{ds}", "demo-waltz", "show"],
        ["dance-type", "list", "{ds}"],
    ],
)
def test_output_into_a_closed_pipe_ends_quietly_with_141(demo, args):
    # The pipe's reading end is closed before the command writes, as `choreo ... | head -1` does once head has its
    # line; closing it first makes the broken pipe certain rather than a race with how much fits in the pipe.
    argv = [sys.executable, "-m", "choreo", *[a.format(ds=demo.root) for a in args]]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    p.stdout.close()
    err = p.stderr.read()
    assert p.wait() == EXIT_CLOSED_PIPE == 141
    assert err == ""  # neither "internal error: BrokenPipeError" nor "Exception ignored ... BrokenPipeError"
