"""The documentation site builds without a warning: every page in the nav, every link and anchor found, every
``::: module`` of the API reference resolved from its docstrings (``mkdocs build --strict``)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
NEEDED = ("mkdocs", "material", "mkdocstrings_handlers.python")


def _missing() -> list[str]:
    missing = []
    for name in NEEDED:
        try:
            if importlib.util.find_spec(name) is None:
                missing.append(name)
        except ModuleNotFoundError:  # a parent package is absent
            missing.append(name)
    return missing


def test_the_site_builds_strictly(tmp_path):
    missing = _missing()
    if missing:
        why = f"the docs extra is not installed ({', '.join(missing)}): pip install -c constraints.txt -e '.[docs]'"
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(why)
        pytest.skip(why)
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")],
        cwd=REPO,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout[-6000:] + r.stderr[-6000:]
    assert (tmp_path / "site" / "api" / "store" / "index.html").read_text().count("doc-heading") > 10


def test_the_readme_links_to_pages_that_exist():
    import re

    readme = (REPO / "README.md").read_text()
    links = re.findall(r"\]\((docs/[^)#]+)", readme)
    assert links, "the README links to the documentation pages"
    assert [link for link in links if not (REPO / link).exists()] == []
