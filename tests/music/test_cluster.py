"""Features on a Dask cluster: equal to a local run, a worker killed mid-job, copies read by URL, bad addresses."""

from __future__ import annotations

import os
import shutil
import signal
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
import soundfile as sf
from poisons import dies_on_poison, dies_on_poison_slowly

from choreo.cli import main
from choreo.dataset import cluster as cl
from choreo.dataset.cluster import Cluster, ClusterError, parse_cluster
from choreo.dataset.music.pipeline import run_features
from choreo.dataset.store import Dataset
from choreo.dataset.tracks import add_track

pytestmark = pytest.mark.slow  # training, clusters, servers or pipelines: minutes in all

# Two real tracks of the release beside the demo's two: 40 s of each (from 20 s in), so that a job lasts long enough
# to be cut by a killed worker while four runs of it stay short.
REAL = (("W", "W/30.mp3"), ("T", "T/7.mp3"))
EXCERPT_S = (20.0, 60.0)
# What differs between two runs by construction: when a file was computed and how long it took.
RUN_COLUMNS = ["created_at", "compute_s"]


@pytest.fixture(scope="module")
def four_tracks(demo_template, release, tmp_path_factory):
    """The demo with two real tracks added, and the same after a local run (the reference)."""
    base = tmp_path_factory.mktemp("cluster") / "base"
    shutil.copytree(demo_template, base)
    ds = Dataset.open(base)
    for dance_type, rel in REAL:
        audio, sr = sf.read(release / "music" / rel, dtype="float32", always_2d=True)
        excerpt = base.parent / f"{dance_type}-{Path(rel).stem}.wav"
        sf.write(excerpt, audio[int(EXCERPT_S[0] * sr) : int(EXCERPT_S[1] * sr)], sr, subtype="PCM_16")
        add_track(ds, excerpt, dance_type)
    ref = base.parent / "local"
    shutil.copytree(base, ref)
    s = run_features(Dataset.open(ref), workers=1)
    assert not s.failed and len(s.results) == 4
    return base, Dataset.open(ref)


def _copy(src, tmp_path, name="ds") -> Dataset:
    shutil.copytree(src, tmp_path / name)
    return Dataset.open(tmp_path / name)


def assert_same_features(ds: Dataset, ref: Dataset) -> None:
    """Same feature rows (cache keys, paths, sizes), byte-equal feature files, same detected grids."""
    got, want = ds.read("features"), ref.read("features")
    key = ["audio_sha256", "kind", "settings_key"]
    got, want = (f.drop(columns=RUN_COLUMNS).sort_values(key).reset_index(drop=True) for f in (got, want))
    pd.testing.assert_frame_equal(got, want)
    for rel in want["path"]:
        assert ds.resolve(rel).read_bytes() == ref.resolve(rel).read_bytes(), rel
    order = ["track_id", "grid", "beat_index"]
    pd.testing.assert_frame_equal(
        ds.read("beats").sort_values(order).reset_index(drop=True),
        ref.read("beats").sort_values(order).reset_index(drop=True),
    )


@pytest.mark.realdata
def test_two_worker_cluster_equals_local_run(four_tracks, tmp_path):
    base, ref = four_tracks
    ds = _copy(base, tmp_path)
    with Cluster("local:2") as cluster:
        cluster.client.wait_for_workers(2, timeout=60)  # both come back
        s = run_features(ds, cluster=cluster)
    assert not s.failed and len(s.results) == 4
    assert len({r.worker for r in s.results}) == 2  # both workers took tracks
    assert_same_features(ds, ref)
    again = run_features(ds, workers=1)  # the cluster's results are the local cache
    assert again.results == [] and len(again.cached) == 4


def _executing(dask_worker) -> list[str]:
    return [str(ts.key) for ts in dask_worker.state.executing]


@pytest.mark.realdata
def test_worker_killed_mid_job_the_job_finishes_and_its_track_is_redone(four_tracks, tmp_path):
    base, ref = four_tracks
    ds = _copy(base, tmp_path)
    mirror = _copy(base, tmp_path, "mirror")  # the copy the workers read, by file:// URL
    out: dict = {}
    with Cluster("local:2") as cluster:
        client = cluster.client
        job = threading.Thread(
            target=lambda: out.update(s=run_features(ds, cluster=cluster, data_url=f"file://{mirror.root.resolve()}"))
        )
        job.start()
        victim, lost = None, []
        deadline = time.monotonic() + 120
        while victim is None and time.monotonic() < deadline:
            for addr, keys in client.run(_executing).items():
                if keys:
                    victim, lost = addr, keys
                    break
            time.sleep(0.2)
        assert victim, "no task started on the cluster"
        time.sleep(1.0)  # well inside the track: extraction takes several seconds
        lost = sorted(set(lost) | {str(k) for k in client.processing(workers=[victim]).get(victim, [])})
        os.kill(client.run(os.getpid, workers=[victim])[victim], signal.SIGKILL)
        job.join(timeout=300)
        assert not job.is_alive()
    s = out["s"]
    assert not s.failed and len(s.results) == 4
    redone = {r.track_id: r.worker for r in s.results if any(k.startswith(f"features-{r.track_id}-") for k in lost)}
    assert redone and all(w and w != victim for w in redone.values())  # finished by another (or the restarted) worker
    assert_same_features(ds, ref)


def test_a_copy_that_is_not_the_datasets_fails_that_track_only(demo, tmp_path):
    mirror = tmp_path / "mirror"
    shutil.copytree(demo.root, mirror)
    waltz = demo.read("tracks").set_index("track_id").loc["demo-waltz", "path"]
    (mirror / waltz).write_bytes((mirror / waltz).read_bytes()[:-1000])  # a partial upload
    with Cluster("local:1") as cluster:
        s = run_features(demo, ["demo-waltz"], cluster=cluster, data_url=f"file://{mirror}")
    (r,) = s.failed
    assert r.worker.startswith("tcp://") and "the copy the workers read is not the dataset's" in r.error
    assert f"FAILED     on worker {r.worker}: " in s.as_text()
    assert demo.read("features").empty  # nothing was stored under the track's key


def test_unreachable_scheduler_is_a_clear_refusal(demo, monkeypatch, capsys):
    monkeypatch.setattr(cl, "CONNECT_TIMEOUT_S", 2.0)
    before = demo.manifest().revision
    t0 = time.monotonic()
    assert main(["features", str(demo.root), "--cluster", "tcp://127.0.0.1:9"]) == 2
    assert time.monotonic() - t0 < 30
    err = capsys.readouterr().err
    assert "--cluster tcp://127.0.0.1:9: no Dask scheduler answered within 2 s" in err and "dask scheduler" in err
    assert "Traceback" not in err and demo.manifest().revision == before


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--cluster", "local:0"], "local:N needs a number of workers from 1 to 512"),
        (["--cluster", "my-laptop"], "expected a Dask scheduler address such as tcp://"),
        (["--cluster", "tcp://host:99999"], "expected a Dask scheduler address"),
        (
            ["--data-url", "s3://bucket/ds"],
            "--data-url is where cluster workers read the dataset's files; it needs --cluster",
        ),
    ],
)
def test_bad_cluster_arguments_exit_2(demo, capsys, argv, match):
    assert main(["features", str(demo.root), *argv]) == 2
    assert match in capsys.readouterr().err


@pytest.mark.parametrize(
    "spec, address, n",
    [
        ("local:3", None, 3),
        ("10.0.0.5:8786", "tcp://10.0.0.5:8786", None),
        ("tls://head.lab:8786", "tls://head.lab:8786", None),
    ],
)
def test_parse_cluster(spec, address, n):
    got = parse_cluster(spec)
    assert (got.address, got.local_workers) == (address, n)
    with pytest.raises(ClusterError, match="local:N"):
        parse_cluster("local:x")


def test_a_task_that_kills_every_worker_fails_alone(monkeypatch):
    with Cluster("local:2") as cluster:
        outs = {o.index: o for o in cluster.map_unordered(dies_on_poison, ["a", "poison", "b"])}
        assert (outs[0].value, outs[2].value) == ("A", "B") and not outs[0].error
        assert outs[1].value is None and outs[1].error == f"{cl.ALLOWED_FAILURES + 1} workers died while running it"
        assert outs[1].worker.startswith("tcp://")
        # The next map runs: on the workers the nannies bring back, or, where a machine under load left the nannies
        # without a worker (seen in CI: none back after 180 s), on a local cluster the map starts again itself. A
        # shorter wait before that restart keeps the test short; a map that still hangs fails here, not CI.
        monkeypatch.setattr(cl, "LOCAL_POLL_S", 1.0)
        monkeypatch.setattr(cl, "LOCAL_REVIVE_S", 15.0)
        got: list = []  # a daemon thread: one that hangs neither blocks the test's end nor pytest's exit
        raised: list = []

        def next_map() -> None:
            try:
                got.extend(cluster.map_ordered(dies_on_poison, ["c"]))
            except Exception as exc:  # said in the assertion below, not lost with the thread
                raised.append(exc)

        runner = threading.Thread(target=next_map, daemon=True)
        runner.start()
        runner.join(timeout=400)
        assert not runner.is_alive(), "the map after the workers' deaths did not finish in 400 s"
        assert got == ["C"], raised


def test_a_task_never_waits_behind_one_that_kills_its_worker(monkeypatch):
    """A task the scheduler had sent to wait behind the killer counted each of its deaths too, and failed beside it
    (seen in CI, at random, with two workers). Tasks are sent only to a free thread: the innocent ones finish, and
    no task other than the killer is ever running where a worker dies."""
    monkeypatch.setattr(cl, "ALLOWED_FAILURES", 1)  # two deaths show it as well as four, at half the restarts
    items = ["poison", "a", "b"]  # on one worker: sent all at once, "a" and "b" waited behind the killer
    with Cluster("local:1") as cluster:
        outs = {o.index: o for o in cluster.map_unordered(dies_on_poison_slowly, items)}
        deaths = [
            e
            for _, e in cluster.client.get_events("all")
            if isinstance(e, dict) and e.get("action") == "remove-worker" and not e.get("expected")
        ]
    assert outs[0].error == f"{cl.ALLOWED_FAILURES + 1} workers died while running it"
    assert [(outs[i].value, outs[i].error) for i in range(1, len(items))] == [(x.upper(), "") for x in items[1:]]
    assert deaths and all(len(e["processing-tasks"]) == 1 for e in deaths), deaths


def test_a_server_that_is_not_a_scheduler_is_a_clear_refusal(demo, capsys):
    """A web server (or proxy) on the port answers HTTP, which Dask would read as a frame length of exabytes."""
    import socket

    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]

    def answer():
        conn, _ = srv.accept()
        conn.recv(1024)
        conn.sendall(b"HTTP/1.1 400 Bad Request\r\nconnection: close\r\ncontent-length: 0\r\n\r\n")
        time.sleep(1)
        conn.close()

    threading.Thread(target=answer, daemon=True).start()
    try:
        assert main(["features", str(demo.root), "--cluster", f"tcp://127.0.0.1:{port}"]) == 2
    finally:
        srv.close()
    err = capsys.readouterr().err
    assert "but not a Dask scheduler" in err and "Traceback" not in err


def test_a_local_cluster_whose_workers_and_nannies_are_gone_is_started_again(monkeypatch):
    """Under load, after a task had killed every worker, the local cluster's nannies were seen gone and a map
    waited for ever: a local cluster without workers is started again, and the map finishes."""
    monkeypatch.setattr(cl, "LOCAL_POLL_S", 0.5)
    monkeypatch.setattr(cl, "LOCAL_REVIVE_S", 2.0)
    with Cluster("local:2") as cluster:
        assert list(cluster.map_ordered(dies_on_poison, ["a"])) == ["A"]
        for nanny in list(cluster._local.workers.values()):
            cluster._local.sync(nanny.close)  # the workers and their nannies end, and nothing restarts them
        deadline = time.monotonic() + 60
        while cluster.workers and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not cluster.workers
        assert list(cluster.map_ordered(dies_on_poison, ["c", "d"])) == ["C", "D"]
        assert sorted(o.value for o in cluster.map_unordered(dies_on_poison, ["e", "f"])) == ["E", "F"]
        cluster.client.wait_for_workers(2, timeout=60)  # both come back


def test_a_finished_task_whose_worker_is_gone_is_run_again(monkeypatch):
    """Seen under load: a task had finished, its worker then died with every nanny, and fetching its value waited
    for ever. The value is fetched under the same watch as the wait: the local cluster is started again and the task
    runs again there."""
    monkeypatch.setattr(cl, "LOCAL_POLL_S", 0.5)
    monkeypatch.setattr(cl, "LOCAL_REVIVE_S", 2.0)
    with Cluster("local:2") as cluster:
        ((_, f),) = list(cluster._stream(dies_on_poison, ["a"], None))  # finished, its value not yet fetched
        for nanny in list(cluster._local.workers.values()):
            cluster._local.sync(nanny.close)  # the value of the finished task goes with its worker
        deadline = time.monotonic() + 60
        while cluster.workers and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not cluster.workers
        worker, value, exc = cluster._result(f)
        assert (value, exc) == ("A", None) and worker.startswith("tcp://")


@pytest.mark.parametrize("misses,starts", [(0, True), (2, True), (3, False)])
def test_a_local_cluster_whose_event_loop_starts_late_is_started_again(misses, starts):
    """Dask gives a new cluster's event loop 10 s to start and otherwise raises a bare AssertionError (seen under
    load): the start is tried again, and after the last try the message says what happened."""
    tries = []

    def fake_local_cluster(**kwargs):
        tries.append(kwargs)
        if len(tries) <= misses:
            raise AssertionError
        return "started"

    cluster = Cluster("local:2")
    if starts:
        assert cluster._start_local(fake_local_cluster) == "started"
        assert len(tries) == misses + 1 and tries[0]["n_workers"] == 2
    else:
        with pytest.raises(ClusterError, match="event loop did not start \\(3 tries"):
            cluster._start_local(fake_local_cluster)
        assert len(tries) == cl.LOCAL_START_TRIES
