"""Independent jobs on a Dask cluster: what ``--cluster ADDRESS`` and ``--cluster local:N`` run on.

The engine is Dask distributed. A cluster is either an existing scheduler
(``tcp://HOST:8786``, started with ``dask scheduler`` and ``dask worker``) or,
for ``local:N``, Dask's own local cluster of N single-threaded worker processes
on this machine.

The contract every caller keeps: a task reads its inputs from a path or an
fsspec URL that every worker can reach, computes, and returns its result to
this process; only this process writes to a dataset. A worker that dies while
running a task loses only that task: the scheduler gives it to another worker
(a lost worker is restarted by its nanny), up to ``ALLOWED_FAILURES`` deaths
per task, after which the task is reported as failed and the others go on.
A task is submitted only when a worker thread is free for it (see ``Cluster._stream``), so
it never waits on a worker behind another task that might kill that worker. A remote cluster
left without any worker is waited for ``REMOTE_WAIT_S``; a scheduler lost mid-run ends the
command at once. Either is a :class:`ClusterError` (exit 2) that says the committed work stays.

Inputs of a task are pickled with cloudpickle and sent to the worker; functions
are sent by reference, so the workers need the same choreo-toolkit installed.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import logging
import os
import re
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from choreo.dataset.store import DatasetError

if TYPE_CHECKING:  # distributed is an extra ([models]), imported when a cluster is used
    from distributed import Client, LocalCluster

log = logging.getLogger(__name__)

LOCAL = "local:"
CONNECT_TIMEOUT_S = 10.0
# Deaths of workers a task may cause before it counts as failed (Dask's own default is 3).
ALLOWED_FAILURES = 3
LOCAL_START_TRIES = 3  # starts of a local cluster whose event loop missed Dask's 10 s (see Cluster._start_local)
LOCAL_POLL_S = 5.0  # how often a map looks whether a local cluster still has workers
REMOTE_WAIT_S = 600.0  # how long a remote cluster that lost every worker is waited for before the command ends
LOCAL_REVIVE_S = 30.0  # a local cluster without any worker this long is started again (see Cluster._stream)
# How long a restarted local cluster is given for its first worker to come up before it may be restarted again: a
# second restart while its workers are still starting would kill them, and count as deaths of the tasks they took.
LOCAL_START_S = 120.0
_ADDRESS = re.compile(r"^(?:(tcp|tls|ws|wss)://)?([A-Za-z0-9.\-_]+|\[[0-9A-Fa-f:]+\]):(\d{1,5})$")


class ClusterError(DatasetError):
    """The cluster cannot be used: a malformed address, no scheduler answers there, or the scheduler was lost while
    the command ran (exit code 2)."""


# What Dask raises here when the scheduler goes away mid-run: the futures cancelled ("scheduler-connection-lost",
# concurrent.futures.CancelledError and distributed's subclasses of it) or a closed comm (CommClosedError, an OSError).
LOST_SCHEDULER = (concurrent.futures.CancelledError, OSError)


@dataclass(frozen=True)
class ClusterSpec:
    """Where to run: a scheduler's address, or a local cluster of ``local_workers`` processes."""

    address: str | None = None
    local_workers: int | None = None

    def __str__(self) -> str:
        return f"{LOCAL}{self.local_workers}" if self.address is None else self.address


def parse_cluster(spec: str) -> ClusterSpec:
    """``local:N`` or a scheduler address (``tcp://HOST:PORT``, ``HOST:PORT``); raises ClusterError otherwise."""
    spec = spec.strip()
    if spec.startswith(LOCAL):
        n = spec[len(LOCAL) :]
        if not n.isdigit() or not 1 <= int(n) <= 512:
            raise ClusterError(f"--cluster {spec!r}: local:N needs a number of workers from 1 to 512, e.g. local:2")
        return ClusterSpec(local_workers=int(n))
    m = _ADDRESS.match(spec)
    if not m or not 0 < int(m.group(3)) < 65536:
        raise ClusterError(
            f"--cluster {spec!r}: expected a Dask scheduler address such as tcp://10.0.0.5:8786 (or local:N)"
        )
    return ClusterSpec(address=spec if m.group(1) else f"tcp://{spec}")


@dataclass
class TaskOutcome:
    """One finished task: its index in the submitted items, the value or the error, and the worker that ran it."""

    index: int
    value: Any
    error: str  # empty when the task returned
    worker: str  # address of the worker that returned it, or the last one that died running it


def _on_worker(fn: Callable[[Any], Any], item: Any) -> tuple[str, Any, BaseException | None]:
    """Runs on the worker: the worker's address with the value, or with the exception (so a failure names its
    worker)."""
    from distributed import get_worker

    worker = get_worker().address
    try:
        return worker, fn(item), None
    except Exception as exc:
        return worker, None, exc


class Cluster:
    """A connection to a Dask cluster (a context manager); a local cluster lives as long as it does."""

    def __init__(self, spec: ClusterSpec | str, connect_timeout_s: float | None = None):
        self.spec = parse_cluster(spec) if isinstance(spec, str) else spec
        self.connect_timeout_s = CONNECT_TIMEOUT_S if connect_timeout_s is None else connect_timeout_s
        self.client: Client | None = None
        self._local: LocalCluster | None = None

    def __enter__(self) -> Cluster:
        return self.connect()

    @contextlib.contextmanager
    def _scheduler_kept(self) -> Iterator[None]:
        """Dask's errors of a lost scheduler as a ClusterError that says what to do: the command ends with exit 2,
        what it committed before stays, and running it again goes on from there."""
        try:
            yield
        except LOST_SCHEDULER as exc:
            if os.environ.get("CHOREO_DEBUG"):
                raise
            reason = re.search(r"reason: ([\w-]+)", str(exc))
            why = (
                f"its tasks were cancelled: {reason.group(1) if reason else 'cancelled'}"
                if isinstance(exc, concurrent.futures.CancelledError)
                else f"{type(exc).__name__}: {str(exc)[:160]}"
            )
            raise ClusterError(
                f"--cluster {self.spec}: lost the connection to the Dask scheduler ({why}); what was committed "
                "before stays, and running the command again goes on from there"
            ) from None

    def _start_local(self, local_cluster: type[LocalCluster]) -> LocalCluster:
        """A local cluster, tried again when its event loop did not start in time.

        Dask gives the thread of a new cluster's event loop 10 s to start and otherwise fails with a bare
        AssertionError (``distributed.utils.LoopRunner``): on a machine busy with other work that happens now and
        then, and a second try starts.
        """

        def start() -> LocalCluster:
            return local_cluster(
                n_workers=self.spec.local_workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )

        for _ in range(LOCAL_START_TRIES - 1):
            try:
                return start()
            except AssertionError:
                continue
        try:
            return start()
        except AssertionError:
            raise ClusterError(
                f"--cluster {self.spec}: Dask's event loop did not start ({LOCAL_START_TRIES} tries of 10 s); "
                "the machine may be overloaded, try again or use fewer workers"
            ) from None

    def connect(self) -> Cluster:
        """Start the local cluster or connect to the scheduler (raises ClusterError when none answers)."""
        import dask
        from distributed import Client, LocalCluster

        if not os.environ.get("CHOREO_DEBUG"):  # a lost scheduler is told by ClusterError, not by Dask's traceback
            logging.getLogger("distributed.client").setLevel(logging.CRITICAL)

        # a k-fold's tasks each carry the corpus on purpose (see _stream): no warning about large graphs
        dask.config.set({"distributed.admin.large-graph-warning-threshold": "1GB"})
        if self.spec.address is None:
            # the scheduler's setting; a scheduler started elsewhere has its own (Dask's default is also 3)
            dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES})
            # One thread per worker: the feature extractors and trainers set their own thread counts,
            # and N workers on N cores is the comparison with N local processes.
            self._local = self._start_local(LocalCluster)
            self.client = Client(self._local)
            return self
        try:
            self.client = Client(self.spec.address, timeout=self.connect_timeout_s)
        except (OSError, TimeoutError) as exc:
            raise ClusterError(
                f"--cluster {self.spec}: no Dask scheduler answered within {self.connect_timeout_s:g} s ({exc}). "
                "Start one with 'dask scheduler' and workers with 'dask worker ADDRESS', "
                "or use --cluster local:N for a cluster on this machine"
            ) from None
        except (
            Exception
        ) as exc:  # a server that is not a scheduler (a web proxy, say) answers with bytes Dask cannot read
            raise ClusterError(
                f"--cluster {self.spec}: something answered there, but not a Dask scheduler "
                f"({type(exc).__name__}: {str(exc)[:120]}); check the address and port (a scheduler's is usually 8786)"
            ) from None
        if not self.workers:
            try:
                self.client.wait_for_workers(1, timeout=self.connect_timeout_s)
            except (OSError, TimeoutError):
                self.close()
                raise ClusterError(
                    f"--cluster {self.spec}: the scheduler has no workers; start some with 'dask worker {self.spec}'"
                ) from None
        return self

    def banner(self, what: str) -> str:
        """The line a command says before it runs on the cluster."""
        return f"cluster {self.spec}: {len(self.workers)} workers {what}".rstrip()

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        # closing after the scheduler was lost must not hide the ClusterError that says so
        if self.client is not None:
            with contextlib.suppress(*LOST_SCHEDULER, TimeoutError):
                self.client.close()
            self.client = None
        if self._local is not None:
            with contextlib.suppress(*LOST_SCHEDULER, TimeoutError):
                self._local.close()
            self._local = None

    @property
    def workers(self) -> list[str]:
        """Addresses of the workers the scheduler knows now."""
        return sorted(self.client.scheduler_info(n_workers=-1)["workers"]) if self.client is not None else []

    def _connected(self) -> Client:
        """The client, once connected."""
        if self.client is None:
            raise RuntimeError("the cluster is not connected; use it as a context manager")
        return self.client

    def _threads(self) -> int:
        """Threads of the workers the scheduler knows now (at least 1, so a map goes on while they come back)."""
        info = self._connected().scheduler_info(n_workers=-1)["workers"]
        return max(1, sum(int(w.get("nthreads", 1)) for w in info.values()))

    def _stream(
        self, fn: Callable[[Any], Any], items: Sequence[Any], labels: Sequence[str] | None
    ) -> Iterator[tuple[int, Any]]:
        """(index, future) of each item as its task finishes, with no more tasks in flight than the workers have
        threads.

        Why not all at once: the scheduler sends a task that waits behind a running one to the same worker (Dask's
        worker saturation holds back only groups far larger than the cluster), and when the running task kills that
        worker, the waiting one counts a death too: after ALLOWED_FAILURES + 1 such deaths an innocent task failed
        with the one that killed. A task submitted only when a thread is free runs at once, alone on its thread.

        On a local cluster left without workers for ``LOCAL_REVIVE_S`` (its nannies gone too, as seen under load
        after a task killed every worker), the workers are started again instead of waiting for ever: nothing else
        would bring them back. A remote cluster is waited for, since its workers may join later.
        """
        from distributed import wait

        if self.client is None:
            raise RuntimeError("the cluster is not connected; use it as a context manager")
        run = uuid.uuid4().hex[:8]
        pending: dict[Any, int] = {}
        nxt = 0

        def top_up() -> None:
            nonlocal nxt
            room = self._threads() - len(pending)
            while room > 0 and nxt < len(items):
                # never a bare number: with keys like "0-..." (the local workers are named 0, 1, ...) the local
                # cluster was seen closing its nannies after a worker died, and the job waited for ever
                label = re.sub(r"[^A-Za-z0-9_.\-]", "_", labels[nxt]) if labels else "task"
                # Each task carries fn (a partial may hold a corpus of tens of MB) rather than sharing one scattered
                # copy: scattered data dies with the workers holding it, a task's own spec can always be run again.
                f = self._connected().submit(
                    _on_worker, fn, items[nxt], key=f"{label}-{run}-{nxt}", priority=len(items) - nxt, pure=False
                )
                pending[f] = nxt
                nxt, room = nxt + 1, room - 1

        try:
            with self._scheduler_kept():
                top_up()  # earlier items first: callers order their work (longest tracks first balances the load)
            idle_since = None
            while pending:
                with self._scheduler_kept():
                    try:
                        done, _ = wait(list(pending), timeout=LOCAL_POLL_S, return_when="FIRST_COMPLETED")
                    except TimeoutError:
                        done = set()
                    finished = [(pending.pop(f), f) for f in done]
                    top_up()  # before the caller takes its results (it may commit each): no worker waits for that
                    idle_since = self._watch(idle_since, bool(done))
                yield from finished
        finally:
            for f in pending:
                f.cancel()

    def map_unordered(
        self, fn: Callable[[Any], Any], items: Sequence[Any], labels: Sequence[str] | None = None
    ) -> Iterator[TaskOutcome]:
        """Run ``fn`` on every item; outcomes as tasks finish. A task that raises, or whose workers all died, is a
        failed outcome."""
        from distributed.scheduler import KilledWorker

        for i, f in self._stream(fn, items, labels):
            try:
                worker, value, exc = self._result(f)
            except KilledWorker as killed:
                yield TaskOutcome(
                    i,
                    None,
                    f"{killed.allowed_failures + 1} workers died while running it",
                    _address(killed.last_worker),
                )
            else:  # an exception inside the task fails that item only; the others go on
                yield TaskOutcome(i, value, _message(exc), worker)
            f.release()

    def _result(self, future):
        """``future.result()``, watched as :meth:`_stream` watches: a finished task's value lives on the
        worker that ran it, so if that worker dies the task runs again, which a local cluster left without
        workers would never do (seen under load: the map waited for ever on a finished task)."""
        idle_since = None
        with self._scheduler_kept():
            while True:
                try:
                    return future.result(timeout=LOCAL_POLL_S)
                except TimeoutError:
                    idle_since = self._watch(idle_since, False)

    def _watch(self, idle_since: float | None, progressed: bool) -> float | None:
        """One look at the cluster while waiting: since when it has had no worker (None: it has some, or the wait
        made progress). A local cluster is started again once that lasts ``LOCAL_REVIVE_S``; a remote one is waited
        for up to ``REMOTE_WAIT_S`` (its workers may join later), then the command ends with ClusterError."""
        if progressed or self.workers:
            return None
        if idle_since is None:
            return time.monotonic()
        if self._local is None:
            if time.monotonic() - idle_since < REMOTE_WAIT_S:
                return idle_since
            raise ClusterError(
                f"--cluster {self.spec}: the scheduler has had no worker for {REMOTE_WAIT_S:g} s; what was committed "
                f"before stays: start workers with 'dask worker {self.spec}' and run the command again"
            )
        if time.monotonic() - idle_since < LOCAL_REVIVE_S:
            return idle_since
        log.warning(
            "the local cluster lost all its workers and none came back; starting %d again", self.spec.local_workers
        )
        self._local.scale(0)
        stop = time.monotonic() + LOCAL_REVIVE_S
        while self._local.workers and time.monotonic() < stop:  # the dead nannies leave the spec first
            time.sleep(0.1)
        self._local.scale(self.spec.local_workers)
        try:
            self._connected().wait_for_workers(1, timeout=LOCAL_START_S)
        except TimeoutError:  # none came up: the next look may restart it again
            pass
        return None

    def map_ordered(
        self, fn: Callable[[Any], Any], items: Iterable[Any], labels: Sequence[str] | None = None
    ) -> Iterator[Any]:
        """Run ``fn`` on every item; values in the items' order. An exception inside a task is raised here, in its
        item's turn."""
        from distributed.scheduler import KilledWorker

        items = list(items)
        ready: dict[int, tuple[Any, BaseException | None]] = {}
        turn = 0
        for i, f in self._stream(fn, items, labels):
            try:
                _, value, exc = self._result(f)
            except KilledWorker as killed:
                value, exc = (
                    None,
                    ClusterError(
                        f"{f.key}: {killed.allowed_failures + 1} workers died while running it, the last "
                        f"{_address(killed.last_worker)}; see the workers' logs"
                    ),
                )
            f.release()
            ready[i] = (value, exc)
            while turn in ready:
                value, exc = ready.pop(turn)
                if exc is not None:
                    raise exc
                yield value
                turn += 1


def _address(worker) -> str:
    return str(getattr(worker, "address", worker))


def _message(exc: BaseException | None) -> str:
    if exc is None:
        return ""
    # the toolkit's own errors already name the file and the problem; anything else is shown with its type
    return str(exc) if isinstance(exc, DatasetError) else f"{type(exc).__name__}: {exc}"
