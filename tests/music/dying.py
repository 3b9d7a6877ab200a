"""A task for the cluster tests that kills the worker running it, in a module of its own.

A worker unpickles a task's function by importing its module; this one imports nothing, so a worker that the
nanny starts again (the tests do that many times) does not first load pandas, pyarrow and the toolkit.
"""

from __future__ import annotations

import os


def dies_on_poison(item: str) -> str:
    if item == "poison":
        os._exit(1)  # the worker process dies, as one killed by the OOM killer would
    return item.upper()
