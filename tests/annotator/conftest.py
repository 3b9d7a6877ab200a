"""Fixtures for tests that start servers: ``servers`` (per test), ``module_servers`` (per module).

Each hands out a :class:`servers.ServerGroup`; at teardown every process it started
or saw is stopped, and the test fails if any was left running (see ``servers.py``).
"""

from __future__ import annotations

from contextlib import contextmanager

import pytest
from servers import ServerGroup


@contextmanager
def _group():
    g = ServerGroup()
    try:
        yield g
    finally:
        left = g.stop()
        if left:
            pytest.fail("processes left running after the test (killed now): " + "; ".join(left))


@pytest.fixture
def servers():
    with _group() as g:
        yield g


@pytest.fixture(scope="module")
def module_servers():
    with _group() as g:
        yield g
