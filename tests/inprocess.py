"""The ``choreo`` command run inside the test process.

The same ``main`` as ``python -m choreo``, without a Python start per command (one start with pandas and pyarrow
costs a second or more of a loaded CI core). tests/cli/test_cli.py runs the real process: its exit status,
its streams and the absence of tracebacks there.
"""

from __future__ import annotations

import contextlib
import io
import subprocess

from choreo.cli import main


def run_cli(*args) -> subprocess.CompletedProcess:
    """``choreo ARGS`` with its exit status and what it printed on stdout and stderr."""
    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return subprocess.CompletedProcess(argv, rc, out.getvalue(), err.getvalue())
