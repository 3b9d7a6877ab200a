"""Servers started by the annotator tests, and the guarantee that none outlives its test.

A :class:`ServerGroup` (handed out by the ``servers`` and ``module_servers``
fixtures of ``conftest.py``) remembers every process it started and every descendant
it has seen (a ``choreo annotate`` command and its Streamlit child); at teardown
it stops what still runs and fails the test if any of them is left, killing the
leftovers so one test's orphan cannot hold the next test's port.
"""

from __future__ import annotations

import socket
import subprocess
import time
import urllib.request

import psutil

STOP_TIMEOUT_S = 10.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_is_free(port: int, address: str = "127.0.0.1") -> bool:
    """Nothing accepts connections on ``port`` and a new server could bind it."""
    with socket.socket() as s:
        s.settimeout(1)
        if s.connect_ex((address, port)) == 0:
            return False
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((address, port))
        except OSError:
            return False
    return True


def _alive(p: psutil.Process) -> bool:
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


class ServerGroup:
    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []
        self.seen: dict[int, psutil.Process] = {}

    def start(self, args: list[str], **popen_kw) -> subprocess.Popen:
        p = subprocess.Popen(args, **popen_kw)
        self.procs.append(p)
        self.note_tree(p)
        return p

    def note_tree(self, p: subprocess.Popen) -> list[psutil.Process]:
        """Remember ``p`` and its descendants now, so they are checked even once orphaned."""
        try:
            root = psutil.Process(p.pid)
            tree = [root, *root.children(recursive=True)]
        except psutil.NoSuchProcess:
            return []
        for q in tree:
            self.seen.setdefault(q.pid, q)
        return tree

    def wait_healthy(self, p: subprocess.Popen, port: int, timeout_s: float = 90.0) -> None:
        """Wait until the Streamlit server of ``p`` answers its health check on ``port``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if p.poll() is not None:
                raise AssertionError(f"{p.args} exited with status {p.returncode} before serving port {port}")
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/_stcore/health", timeout=2) as r:
                    if r.read().decode().strip() == "ok":
                        self.note_tree(p)
                        return
            except OSError:
                time.sleep(0.3)
        raise AssertionError(f"nothing answered on port {port} within {timeout_s:.0f} s")

    def stop(self) -> list[str]:
        """Stop every started process; return the processes that were still alive afterwards."""
        for p in self.procs:
            self.note_tree(p)
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(STOP_TIMEOUT_S)
        _, still = psutil.wait_procs([q for q in self.seen.values() if _alive(q)], timeout=STOP_TIMEOUT_S)
        left = []
        for q in still:
            if not _alive(q):
                continue
            try:
                left.append(f"pid {q.pid}: {' '.join(q.cmdline())[:200]}")
                q.kill()
            except psutil.NoSuchProcess:
                pass
        return left
