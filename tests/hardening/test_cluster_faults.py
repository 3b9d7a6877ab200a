"""A Dask scheduler lost mid-run: the command ends with exit 2 and a message saying what to do, no traceback,
and what it committed before stays."""

from __future__ import annotations

import concurrent.futures

import pytest
from inprocess import run_cli

pytest.importorskip("distributed")

from distributed.comm.core import CommClosedError  # noqa: E402

from choreo.dataset.cluster import Cluster, ClusterError  # noqa: E402


class _FakeFuture:
    def __init__(self, key):
        self.key = key

    def cancel(self):
        pass

    def release(self):
        pass


class _FakeClient:
    """A client whose scheduler answers until ``wait`` is called: then it is gone, as Dask reports it."""

    def __init__(self):
        self.submitted = 0

    def scheduler_info(self, n_workers=-1):
        return {"workers": {"tcp://w1": {"nthreads": 1}}}

    def submit(self, fn, *args, key, **kw):
        self.submitted += 1
        return _FakeFuture(key)

    def close(self):
        raise CommClosedError("in <TCP (closed)>: Stream is closed")  # closing a lost client: must not hide the cause


@pytest.mark.parametrize(
    "lost, says",
    [
        (
            concurrent.futures.CancelledError("1 Future cancelled for reason: scheduler-connection-lost."),
            "its tasks were cancelled: scheduler-connection-lost",
        ),
        (CommClosedError("in <TCP (closed) ConnectionPool.identity>: Stream is closed"), "CommClosedError: in <TCP"),
    ],
)
def test_a_lost_scheduler_is_a_cluster_error(monkeypatch, lost, says):
    import distributed

    def wait(*a, **kw):
        raise lost

    monkeypatch.setattr(distributed, "wait", wait)
    c = Cluster("tcp://10.0.0.5:8786")
    c.client = _FakeClient()
    with pytest.raises(ClusterError, match=f"lost the connection to the Dask scheduler \\({says}.*running the command"):
        list(c.map_unordered(abs, [1, 2, 3]))
    c.close()  # a lost scheduler's client closes without an error
    assert c.client is None


def test_features_on_a_lost_cluster_exits_2_and_keeps_the_dataset(demo, monkeypatch):
    import distributed

    def connect(self):
        self.client = _FakeClient()
        return self

    def wait(*a, **kw):
        raise concurrent.futures.CancelledError("1 Future cancelled for reason: scheduler-connection-lost.")

    monkeypatch.setattr(Cluster, "connect", connect)
    monkeypatch.setattr(distributed, "wait", wait)
    rev = demo.manifest().revision
    r = run_cli("features", demo.root, "--cluster", "tcp://10.0.0.5:8786")
    assert r.returncode == 2, r.stderr
    assert "lost the connection to the Dask scheduler" in r.stderr and "Traceback" not in r.stderr
    assert demo.manifest().revision == rev


def _slow(x):
    import time

    time.sleep(1.0)
    return x


@pytest.mark.slow
def test_a_local_cluster_whose_scheduler_closes_mid_run(capfd):
    """A real local cluster: the scheduler closed after the first result; the map ends with ClusterError at once,
    and the client in this process logs no traceback (the local workers, processes of their own, may log theirs
    while they try to reach the scheduler that is gone: a remote cluster's workers log on their own machines)."""
    import dask

    got = []
    with dask.config.set({"distributed.comm.timeouts.connect": "3s"}):
        with pytest.raises(ClusterError, match="lost the connection to the Dask scheduler"):
            with Cluster("local:1") as c:
                for o in c.map_unordered(_slow, list(range(6))):
                    got.append(o.value)
                    if len(got) == 1:
                        c.client.sync(c._local.scheduler.close)
    assert got == [0]
    assert "distributed.client - ERROR" not in capfd.readouterr().err


def test_a_remote_cluster_that_lost_every_worker_ends_the_command_after_a_while(monkeypatch):
    import distributed

    import choreo.dataset.cluster as cl

    class NoWorkers(_FakeClient):
        def scheduler_info(self, n_workers=-1):
            return {"workers": {}}

    def wait(*a, **kw):
        raise TimeoutError  # nothing finishes: no worker runs the tasks

    monkeypatch.setattr(distributed, "wait", wait)
    monkeypatch.setattr(cl, "REMOTE_WAIT_S", 0.0)
    c = Cluster("tcp://10.0.0.5:8786")
    c.client = NoWorkers()
    with pytest.raises(ClusterError, match="the scheduler has had no worker for 0 s; what was committed before stays"):
        list(c.map_unordered(abs, [1, 2]))
