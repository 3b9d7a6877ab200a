"""`choreo annotate` (the README's main command): serves the app on localhost and owns its server.

Stopping the command (SIGTERM from a service manager or script, SIGINT from Ctrl-C,
SIGHUP from a closed terminal) stops the Streamlit child with it, exits 130 and
frees the port; every test here runs under the ``servers`` fixture, which fails
if any process it saw is left running.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest
from servers import ServerGroup, free_port, port_is_free

pytestmark = pytest.mark.slow  # training, clusters, servers or pipelines: minutes in all

PORT_FREE_WITHIN_S = 5.0


def annotate(servers: ServerGroup, *args: str, env: dict | None = None) -> subprocess.Popen:
    return servers.start(
        [sys.executable, "-m", "choreo", "annotate", "--headless", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def wait_port_free(port: int, within_s: float = PORT_FREE_WITHIN_S) -> float:
    t0 = time.monotonic()
    while not port_is_free(port):
        if time.monotonic() - t0 > within_s:
            raise AssertionError(f"port {port} still served {within_s:.0f} s after the command stopped")
        time.sleep(0.1)
    return time.monotonic() - t0


def test_annotate_serves_the_demo(servers, tmp_path):
    port = free_port()
    p = annotate(servers, "--port", str(port), env={**os.environ, "CHOREO_HOME": str(tmp_path)})
    servers.wait_healthy(p, port)
    assert (tmp_path / "demo-dataset" / "dataset.json").exists()
    from choreo.dataset.music.pipeline import load_grid, tracks_without_features
    from choreo.dataset.store import Dataset

    demo = Dataset.open(tmp_path / "demo-dataset")
    assert tracks_without_features(demo) == []  # its figure shows activations and chroma from the first visit
    assert load_grid(demo, "demo-waltz")[0] == "corrected"  # on the demo's exact grid
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as r:
        assert r.status == 200
    # bound to localhost only
    host_ip = socket.gethostbyname(socket.gethostname())
    if not host_ip.startswith("127."):
        with socket.socket() as s:
            s.settimeout(1)
            assert s.connect_ex((host_ip, port)) != 0


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP], ids=lambda s: s.name)
def test_a_signal_stops_the_server_and_frees_the_port(servers, demo, sig):
    port = free_port()
    p = annotate(servers, str(demo.root), "--port", str(port))
    servers.wait_healthy(p, port)
    server = [q for q in servers.note_tree(p) if q.pid != p.pid]
    assert server, "the command should run the app server as its child"

    p.send_signal(sig)
    out, _ = p.communicate(timeout=PORT_FREE_WITHIN_S)
    assert p.returncode == 130, out
    assert f"stopped on {sig.name}" in out
    assert "annotator on http://127.0.0.1:" in out and "You can now view" not in out  # its own words, not Streamlit's
    wait_port_free(port)
    assert not any(q.is_running() and q.status() != "zombie" for q in server)

    # the port is usable again at once: a second annotator starts on it
    p2 = annotate(servers, str(demo.root), "--port", str(port))
    servers.wait_healthy(p2, port)
    p2.terminate()
    assert p2.wait(PORT_FREE_WITHIN_S) == 130
    wait_port_free(port)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the parent-death signal is Linux's")
def test_the_server_stops_when_the_command_is_killed(servers, demo):
    port = free_port()
    p = annotate(servers, str(demo.root), "--port", str(port))
    servers.wait_healthy(p, port)
    p.kill()  # SIGKILL: nothing can be forwarded, the kernel tells the child
    p.wait(5)
    wait_port_free(port)


def test_a_port_in_use_is_refused_before_starting(servers, demo):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        p = annotate(servers, str(demo.root), "--port", str(port))
        out, _ = p.communicate(timeout=60)
    assert p.returncode == 2, out
    assert f"port {port} on 127.0.0.1 is in use" in out and "Traceback" not in out


def test_the_fixture_catches_an_orphan():
    """The check itself can fail: a grandchild left behind by a killed parent is reported."""
    g = ServerGroup()
    parent = g.start(
        [
            sys.executable,
            "-c",
            "import subprocess, sys, time; "
            "subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)']); time.sleep(60)",
        ]
    )
    deadline = time.monotonic() + 10
    while len(g.note_tree(parent)) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    parent.kill()  # the grandchild is orphaned, as the server was before `choreo annotate` forwarded signals
    left = g.stop()
    assert len(left) == 1 and "time.sleep(60)" in left[0]
