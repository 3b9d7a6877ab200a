"""A tiny study made once from the demo dataset: its two songs, the expert, the low anchor and an n-gram run.

``study_template`` is built once per session (features, a run, six small videos: seconds);
``tiny_study`` is a fresh copy for one test. The annotator tests' server fixtures
(``module_servers``) are shared from ``tests/annotator``.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "annotator"))
from servers import ServerGroup  # noqa: E402

SONGS = ["demo-waltz", "demo-chacha"]


@pytest.fixture(scope="session")
def study_template(tmp_path_factory) -> Path:
    from choreo.cli import main
    from choreo.dataset.demo import build_demo
    from choreo.dataset.music.pipeline import run_features

    root = tmp_path_factory.mktemp("study")
    run_features(build_demo(root / "ds"), workers=1)
    assert (
        main(["train", "cau", str(root / "ds"), "--model", "ngram", "-o", str(root / "ngram"), "--heldout", "0"]) == 0
    )
    argv = ["study", "create", str(root / "ds"), "-o", str(root / "study"), "--songs", *SONGS]
    argv += ["--systems", f"expert,ngram={root / 'ngram'}", "--fps", "10", "--size", "320x240"]
    assert main(argv) == 0
    return root


@pytest.fixture
def tiny_study(study_template, tmp_path) -> Path:
    """A fresh copy of the tiny study (its folder; the dataset and the run sit beside it)."""
    shutil.copytree(study_template, tmp_path / "t")
    return tmp_path / "t" / "study"


@pytest.fixture(scope="module")
def module_servers():
    g = ServerGroup()
    try:
        yield g
    finally:
        left = g.stop()
        if left:
            pytest.fail("processes left running after the test (killed now): " + "; ".join(left))
