"""Shared fixtures: datasets the tests make themselves, and the real release in ../shared."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from dataset.demo import build_demo
from dataset.store import Dataset

REPO = Path(__file__).resolve().parent.parent
RELEASE = Path(os.environ.get("CHOREONET_RELEASE", REPO.parent / "shared" / "choreonet"))


@pytest.fixture(scope="session")
def demo_template(tmp_path_factory) -> Path:
    return build_demo(tmp_path_factory.mktemp("demo") / "ds").root


@pytest.fixture
def demo(demo_template, tmp_path) -> Dataset:
    """A fresh copy of the demo dataset for one test."""
    dst = tmp_path / "demo"
    shutil.copytree(demo_template, dst)
    return Dataset.open(dst)


@pytest.fixture(scope="session")
def release() -> Path:
    """The real ChoreoNet release; missing it fails under CI and skips elsewhere."""
    if not (RELEASE / "choreography").is_dir():
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"the real release is missing at {RELEASE}; CI must provide ../shared/choreonet")
        pytest.skip(f"real release not found at {RELEASE}")
    return RELEASE


@pytest.fixture(scope="session")
def release_ds(release, tmp_path_factory) -> Dataset:
    """The real release imported once per test session (read-only use)."""
    from dataset.recipes.choreonet import import_release

    dst = tmp_path_factory.mktemp("release") / "ds"
    import_release(release, dst)
    return Dataset.open(dst)
