"""Tasks for the cluster tests that kill their worker. Kept in a module of their own, importing nothing heavy: each
worker a nanny restarts imports the module of the function it runs, and the test module imports the toolkit."""

from __future__ import annotations

import os
import time


def dies_on_poison(item: str) -> str:
    if item == "poison":
        os._exit(1)  # the worker process dies, as one killed by the OOM killer would
    return item.upper()


def dies_on_poison_slowly(item: str) -> str:
    if item == "poison":
        time.sleep(0.5)  # long enough for the scheduler to send the worker what it would queue behind this task
        os._exit(1)
    return item.upper()
