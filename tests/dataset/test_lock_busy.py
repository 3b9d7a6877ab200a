"""``Dataset.lock_busy``: a writer about to wait for the dataset lock can tell that another holds it, in another
process or another thread of its own, and the look takes nothing."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

from choreo.dataset.store import Dataset

HOLD = """
import sys, time
from choreo.dataset.store import Dataset
with Dataset.open(sys.argv[1]).lock():
    print("held", flush=True)
    time.sleep(30)
"""


def test_another_process_holding_the_lock_is_seen(demo: Dataset):
    assert not demo.lock_busy()
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(demo.root)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        assert demo.lock_busy()
    finally:
        p.kill()
        p.wait()
    assert not demo.lock_busy()
    with demo.lock(timeout_s=1):  # the look took nothing: the lock is free for a writer
        pass


def test_another_thread_holding_the_lock_is_seen(demo: Dataset):
    held, done = threading.Event(), threading.Event()

    def writer():
        with demo.lock():
            held.set()
            done.wait(10)

    t = threading.Thread(target=writer)
    t.start()
    try:
        assert held.wait(10)
        assert demo.lock_busy()
    finally:
        done.set()
        t.join()
    deadline = time.time() + 5
    while demo.lock_busy() and time.time() < deadline:
        time.sleep(0.05)
    assert not demo.lock_busy()
