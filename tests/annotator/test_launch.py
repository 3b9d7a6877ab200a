"""`choreo annotate` (the README's main command) builds the demo dataset and serves the app on localhost."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.request


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_annotate_serves_the_demo(tmp_path):
    port = free_port()
    env = {**os.environ, "CHOREO_HOME": str(tmp_path)}
    p = subprocess.Popen([sys.executable, "-m", "choreo", "annotate", "--headless", "--port", str(port)],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.time() + 90
        while time.time() < deadline:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/_stcore/health", timeout=2) as r:
                    if r.read().decode().strip() == "ok":
                        break
            except OSError:
                time.sleep(0.5)
        else:
            raise AssertionError("the app did not answer within 90 s")
        assert (tmp_path / "demo-dataset" / "dataset.json").exists()
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as r:
            assert r.status == 200
        # bound to localhost only
        host_ip = socket.gethostbyname(socket.gethostname())
        if host_ip != "127.0.0.1" and not host_ip.startswith("127."):
            with socket.socket() as s:
                s.settimeout(1)
                assert s.connect_ex((host_ip, port)) != 0
    finally:
        p.terminate()
        p.wait(10)
