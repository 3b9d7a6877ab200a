"""Hostile exchange files and run folders (tests/fuzz/exchange_fuzz.py): every importer and every command that reads
a run folder ends each case in exit 0 or 2, the file named, nothing written on exit 2, under a memory limit of 1 GiB.

The fast lane runs four cases of each exchange importer; the slow lane (``-m slow``) runs
``CHOREO_EXCHANGE_FUZZ_CASES`` (40) of each importer and half as many of each run-folder command with each model:
560 cases, about a minute and a half on two cores. The figures are printed at the end of the module."""

from __future__ import annotations

import json
import os
import shutil
import time

import exchange_fuzz as ef
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from inprocess import run_cli

FAST = int(os.environ.get("CHOREO_EXCHANGE_FUZZ_FAST", "4"))
SLOW = int(os.environ.get("CHOREO_EXCHANGE_FUZZ_CASES", "40"))
FIGURES = ef.Figures()


@pytest.fixture(scope="module")
def bases(demo_template, tmp_path_factory):
    """The demo exported in every format: the files the cases start from, and a dataset copy per command."""
    root = tmp_path_factory.mktemp("exchange-fuzz")
    out = {}
    for suffix in (".txt", ".csv", ".svl", ".eaf"):
        assert run_cli("export-steps", demo_template, "DEMO_W_1", "-o", root / f"steps{suffix}").returncode == 0
        out[f"steps{suffix}"] = (root / f"steps{suffix}").read_text()
    for suffix in (".txt", ".csv", ".svl", ".jams"):
        assert run_cli("export-beats", demo_template, "demo-waltz", "-o", root / f"beats{suffix}").returncode == 0
        out[f"beats{suffix}"] = (root / f"beats{suffix}").read_text()
    assert run_cli("export-labelstudio", demo_template, "-o", root / "ls", "--dances", "DEMO_W_1").returncode == 0
    task = json.loads((root / "ls" / "tasks.json").read_text())[0]
    result = task["predictions"][0]["result"]
    task.update(id=3, annotations=[{"id": 7, "completed_by": {"email": "ana@example.org"}, "result": result}])
    out["labelstudio"] = [task]
    outside = {"id": 40, "data": {"audio": "/data/upload/1/song.wav"}, "annotations": task["annotations"]}
    out["labelstudio_outside"] = [outside]  # a project of its own: audio only, no dance of ours
    out["root"] = root
    return out


def _case(bases, demo_template, what: str, name: str, data: bytes, argv) -> None:
    root = bases["root"] / what.replace(" ", "_")
    ds = root / "ds"
    if not ds.exists():
        ef.reset_dataset(demo_template, ds)
    f = root / name
    f.write_bytes(data)
    before = ef.snapshot(ds)
    res = ef.run_case([str(a) for a in argv(ds, f)])
    wrote = [] if res["rc"] == 0 else [k for k, v in ef.snapshot(ds).items() if before.get(k) != v]
    wrote += [k for k in before if not (ds / k).exists()] if res["rc"] != 0 else []
    FIGURES.add(what, res, [str(f), str(ds)], wrote, conflict_ok=what.startswith("import-labelstudio"))


def _steps(ds, f):
    return ["import-steps", ds, "DEMO_W_1", f, "--annotator", "Ana"]


def _beats(ds, f):
    return ["import-beats", ds, "demo-waltz", f]


def _new(ds, f):
    return ["import-steps", ds, "--new", "--track", "demo-waltz", "--dance-type", "W", f, "--annotator", "Ana"]


def _ls(ds, f):
    return ["import-labelstudio", ds, f]


def _ls_new(ds, f):
    return ["import-labelstudio", ds, f, "--new", "--track", "demo-waltz", "--dance-type", "W"]


SVL_ATTRS = ["frame", "duration", "sampleRate", "value", "label"]
EAF_ATTRS = ["TIME_VALUE", "TIME_SLOT_REF1", "TIME_SLOT_REF2", "ANNOTATOR", "TIER_ID"]

# (what, base, file name, strategy of the base's text, command)
IMPORTERS = [
    ("import-steps .txt", "steps.txt", "f.txt", lambda b: ef.label_file(b, "\t"), _steps),
    ("import-beats .txt", "beats.txt", "f.txt", lambda b: ef.label_file(b, "\t"), _beats),
    ("import-steps .csv", "steps.csv", "f.csv", lambda b: ef.label_file(b, ","), _steps),
    ("import-beats .csv", "beats.csv", "f.csv", lambda b: ef.label_file(b, ","), _beats),
    ("import-steps .svl", "steps.svl", "f.svl", lambda b: ef.xml_file(b, SVL_ATTRS), _steps),
    ("import-beats .svl", "beats.svl", "f.svl", lambda b: ef.xml_file(b, SVL_ATTRS), _beats),
    ("import-steps .eaf", "steps.eaf", "f.eaf", lambda b: ef.xml_file(b, EAF_ATTRS), _steps),
    ("import-beats .jams", "beats.jams", "f.jams", lambda b: ef.json_file(json.loads(b)), _beats),
    ("import-labelstudio", "labelstudio", "f.json", ef.json_file, _ls),
    ("import-labelstudio --new", "labelstudio_outside", "f.json", ef.json_file, _ls_new),
    ("import-steps --new .eaf", "steps.eaf", "f.eaf", lambda b: ef.xml_file(b, EAF_ATTRS), _new),
]


def _importer_test(n: int, what: str, base: str, name: str, strategy, argv):
    @settings(
        max_examples=n,
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.large_base_example],
    )
    @given(data=st.data())
    def run(bases, demo_template, data):
        _case(bases, demo_template, what, name, data.draw(strategy(bases[base])), argv)

    return run


@pytest.mark.parametrize("what, base, name, strategy, argv", IMPORTERS, ids=[i[0] for i in IMPORTERS])
def test_exchange_importers_fast(bases, demo_template, what, base, name, strategy, argv):
    _importer_test(FAST, what, base, name, strategy, argv)(bases, demo_template)
    assert not FIGURES.problems, FIGURES.problems


@pytest.mark.slow
@pytest.mark.parametrize("what, base, name, strategy, argv", IMPORTERS, ids=[i[0] for i in IMPORTERS])
def test_exchange_importers(bases, demo_template, what, base, name, strategy, argv):
    _importer_test(SLOW, what, base, name, strategy, argv)(bases, demo_template)
    assert not FIGURES.problems, FIGURES.problems


# -- run folders -----------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A featured demo with an n-gram run and a one-epoch ChoreoNet run."""
    from choreo.dataset.demo import build_demo
    from choreo.dataset.music.pipeline import run_features

    root = tmp_path_factory.mktemp("run-fuzz")
    run_features(build_demo(root / "ds"), workers=1)
    for model, extra in (("ngram", ()), ("choreonet", ("--epochs", "1"))):
        r = run_cli("train", "cau", root / "ds", "--model", model, "--heldout", "0", "-o", root / model, *extra)
        assert r.returncode == 0, r.stderr
    return root


@st.composite
def run_folder(draw, base: dict, weights: bytes):
    """(run.json bytes or a special, weights bytes or a special) of a run folder from a stranger."""
    meta = draw(ef.json_file(base))
    if draw(st.integers(0, 9)) == 0:
        meta = draw(st.sampled_from(["fifo", "dev_zero", "dir", "loop"]))
    how = draw(st.sampled_from(["same", "same", "cut", "flip", "header", "fifo"]))
    if how in ("cut", "flip"):
        w = ef._bytes_mutation(weights, how, draw(st.integers(0, len(weights))), draw(st.integers(0, 255)))
    elif how == "header":  # the safetensors header: its length (8 bytes) and its JSON
        w = ef._bytes_mutation(weights, "flip", draw(st.integers(0, 200)), draw(st.integers(0, 255)))
    else:
        w = weights if how == "same" else how
    return meta, w


def _place(folder, meta, weights) -> None:
    if folder.exists() or folder.is_symlink():
        shutil.rmtree(folder) if folder.is_dir() and not folder.is_symlink() else folder.unlink()
    folder.mkdir(parents=True)
    for name, content in (("run.json", meta), ("weights.safetensors", weights)):
        p = folder / name
        if content is None:
            continue
        if content == "fifo":
            os.mkfifo(p)
        elif content == "dev_zero":
            p.symlink_to("/dev/zero")
        elif content == "dir":
            p.mkdir()
        elif content == "loop":
            (folder / "again").symlink_to("..")
            p.write_text("{}")
        else:
            p.write_bytes(content)


RUN_COMMANDS = [
    ("runs --search", lambda ds, run, out: ["runs", ds, "--search", run.parent]),
    ("retrain", lambda ds, run, out: ["retrain", run, ds, "-o", out]),
    ("evaluate cau --on", lambda ds, run, out: ["evaluate", "cau", run, "--on", ds]),
]


@pytest.mark.slow
@pytest.mark.parametrize("what, argv", RUN_COMMANDS, ids=[c[0] for c in RUN_COMMANDS])
@pytest.mark.parametrize("model", ["ngram", "choreonet"])
def test_run_folder_commands(runs, tmp_path_factory, what, argv, model):
    base = json.loads((runs / model / "run.json").read_text())
    weights = (runs / "choreonet" / "weights.safetensors").read_bytes() if model == "choreonet" else None
    work = tmp_path_factory.mktemp("cases")
    ds = runs / "ds"

    @settings(max_examples=SLOW // 2, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))  # fmt: skip
    @given(data=st.data())
    def run(data):
        meta, w = data.draw(run_folder(base, weights or b""))
        folder, out = work / "search" / "run", work / "out"
        _place(folder, meta, w if model == "choreonet" else None)
        before = ef.snapshot(ds)
        res = ef.run_case([str(a) for a in argv(ds, folder, out)])
        wrote = [k for k, v in ef.snapshot(ds).items() if before.get(k) != v]
        if res["rc"] != 0 and out.exists():
            wrote.append(str(out))
        shutil.rmtree(out, ignore_errors=True)
        FIGURES.add(what, res, [str(folder), str(ds)], wrote)

    run()
    assert not FIGURES.problems, FIGURES.problems


@pytest.fixture(scope="module", autouse=True)
def _report():
    """The figures at the end of the module: on stderr with ``-s``, and in CHOREO_EXCHANGE_FUZZ_REPORT if set."""
    t0 = time.monotonic()
    yield
    FIGURES.seconds = time.monotonic() - t0
    if FIGURES.cases:
        text = "exchange fuzz:\n  " + "\n  ".join(FIGURES.lines() + FIGURES.problems[:20]) + "\n"
        print("\n" + text)
        if os.environ.get("CHOREO_EXCHANGE_FUZZ_REPORT"):
            with open(os.environ["CHOREO_EXCHANGE_FUZZ_REPORT"], "a") as fh:
                fh.write(text)
