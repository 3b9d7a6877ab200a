"""Run folders from strangers: ``runs`` lists every run it finds, broken ones with their reason (exit 0);
``retrain`` refuses a broken input run before it writes anything; links to run folders are followed everywhere."""

from __future__ import annotations

import json
import os
import shutil

import pytest
from inprocess import run_cli

from choreo.baselines.cau.runfolder import run_files

HUGE = "9" * 5000


def _broken(tmp_path):
    """A search folder of run folders that cannot be read, each for a reason a stranger's folder may have."""
    s = tmp_path / "search"
    for name, text in [
        ("list", "[1, 2]"),
        ("digits", '{"format": 2, "dataset_revision": ' + HUGE + "}"),
        ("nan", '{"format": NaN}'),
        ("deep", "[" * 100_000),
        ("fields", json.dumps({"format": 2, "kind": "ngram", "split": "all"})),
        ("binary", b"\xff\xfe\x00"),
    ]:
        (s / name).mkdir(parents=True)
        p = s / name / "run.json"
        p.write_bytes(text) if isinstance(text, bytes) else p.write_text(text)
    (s / "device").mkdir()
    (s / "device" / "run.json").symlink_to("/dev/zero")
    (s / "loop").mkdir()
    (s / "loop" / "again").symlink_to("..")  # a link loop ends the walk there
    return s


def test_runs_lists_every_broken_run_with_its_reason_and_exits_0(demo, tmp_path):
    s = _broken(tmp_path)
    r = run_cli("runs", demo.root, "--search", s)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("broken: ")]
    assert len(lines) == 7, r.stdout
    for name, says in [
        ("list", "a JSON list, not an object"),
        ("digits", "not valid JSON (an integer of over 4300 digits)"),
        ("nan", "NaN is not a number JSON allows"),
        ("deep", "nested too deeply"),
        ("fields", "(the top level): missing 'model_config', 'train_config'"),
        ("binary", "not UTF-8"),
        ("device", "device"),
    ]:
        assert any(f"{s / name}/run.json" in ln and says in ln for ln in lines), (name, r.stdout)
    assert all(len(ln) < 400 for ln in lines)
    j = run_cli("runs", demo.root, "--search", s, "--format", "json")
    assert j.returncode == 0 and len([x for x in json.loads(j.stdout) if x.get("broken")]) == 7


def test_a_linked_folder_is_walked_once_and_a_loop_ends(tmp_path):
    (tmp_path / "real" / "r1").mkdir(parents=True)
    (tmp_path / "real" / "r1" / "run.json").write_text("{}")
    (tmp_path / "top").mkdir()
    (tmp_path / "top" / "link").symlink_to(tmp_path / "real")
    (tmp_path / "top" / "link2").symlink_to(tmp_path / "real")
    (tmp_path / "real" / "up").symlink_to(tmp_path / "top")
    found = list(run_files(tmp_path / "top"))
    assert found == [tmp_path / "top" / "link" / "r1" / "run.json"]


def test_retrain_refuses_a_broken_run_and_writes_nothing(demo, tmp_path):
    s = _broken(tmp_path)
    for name in ("list", "digits", "fields", "device"):
        out = tmp_path / f"out-{name}"
        r = run_cli("retrain", s / name, demo.root, "-o", out)
        assert r.returncode == 2, (name, r.stderr)
        assert str(s / name) in r.stderr and "Traceback" not in r.stderr
        assert not out.exists()


# -- with trained runs: a network's weights checked against its configuration ---------------------------------


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from choreo.dataset.demo import build_demo
    from choreo.dataset.music.pipeline import run_features

    root = tmp_path_factory.mktemp("runs")
    run_features(build_demo(root / "ds"), workers=1)
    for model, extra in (("ngram", ()), ("choreonet", ("--epochs", "1"))):
        r = run_cli("train", "cau", root / "ds", "--model", model, "--heldout", "0", "-o", root / model, *extra)
        assert r.returncode == 0, r.stderr
    return root


@pytest.mark.slow
def test_broken_weights_are_listed_and_refused_and_a_linked_run_is_followed(trained, tmp_path):
    ds, net = trained / "ds", trained / "choreonet"
    s = tmp_path / "s"
    shutil.copytree(net, s / "good")
    shutil.copytree(net, s / "cut")
    (s / "cut" / "weights.safetensors").write_bytes((net / "weights.safetensors").read_bytes()[:1000])
    shutil.copytree(net, s / "other")
    meta = json.loads((net / "run.json").read_text())
    meta["model_config"]["embed_dim"] = 64
    (s / "other" / "run.json").write_text(json.dumps(meta))
    (s / "fifo").mkdir()
    shutil.copy(net / "run.json", s / "fifo" / "run.json")
    os.mkfifo(s / "fifo" / "weights.safetensors")
    (s / "linked").symlink_to(trained / "ngram")
    r = run_cli("runs", ds, "--search", s)
    assert r.returncode == 0, r.stderr
    assert f"| {s / 'good'} | choreonet |" in r.stdout and f"| {s / 'linked'} | ngram |" in r.stdout
    assert "weights.safetensors: the weights do not fit the run's model configuration" in r.stdout
    assert f"broken: {s / 'cut'}:" in r.stdout and "FIFO" in r.stdout
    for name in ("cut", "other", "fifo"):
        out = tmp_path / f"out-{name}"
        assert run_cli("retrain", s / name, ds, "-o", out).returncode == 2 and not out.exists()
    # a run without held-out tracks cannot be compared after retraining: refused before training
    r = run_cli("retrain", s / "linked", ds, "-o", tmp_path / "out")
    assert r.returncode == 2 and "none of the run's held-out tracks" in r.stderr and not (tmp_path / "out").exists()
    r = run_cli("retrain", s / "linked", ds, "-o", tmp_path / "out", "--fail-below", s / "cut")
    assert r.returncode == 2 and str(s / "cut") in r.stderr and not (tmp_path / "out").exists()
