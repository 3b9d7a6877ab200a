"""The checked layers pass the type checker, with the settings in pyproject.toml ([tool.mypy]: what it checks).

mypy keeps its cache in .mypy_cache at the repository root, so a run after a small change takes seconds; a cold run
(a fresh clone) about a minute.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_the_checked_layers_pass_the_type_checker():
    r = subprocess.run([sys.executable, "-m", "mypy"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-8000:] + r.stderr[-2000:]
