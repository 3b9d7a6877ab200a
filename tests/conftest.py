"""Shared fixtures: datasets the tests make themselves, and the real release in ../shared."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from filelock import FileLock
from hypothesis import settings

# Hypothesis checks properties, not speed (benchmarks/ measures that): no per-example deadline, which
# a loaded CI machine would otherwise turn into failures that say nothing about the code.
settings.register_profile("toolkit", deadline=None)
settings.load_profile("toolkit")

from choreo.dataset.demo import build_demo  # noqa: E402  (after the profile: it applies to every test)
from choreo.dataset.store import Dataset  # noqa: E402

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


def _release_ds_path(tmp_path_factory) -> Path:
    """Where a test run keeps its one import of the release: the run's directory, above each worker's."""
    base = tmp_path_factory.getbasetemp()
    return (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "release" / "ds"


def _import_release_once(dst: Path) -> Dataset:
    from choreo.dataset.recipes.choreonet import import_release

    dst.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(dst.parent / "import.lock")):
        if not (dst / "dataset.json").exists():
            import_release(RELEASE, dst)
    return Dataset.open(dst)


@pytest.fixture(scope="session")
def release_ds(release, tmp_path_factory) -> Dataset:
    """The real release imported once per test run (read-only use).

    The test workers (pytest-xdist) share one import: the first to get here imports while the
    others wait, then open it (or the controller made it before they started: ``pytest_sessionstart``).
    Importing takes about half a minute.
    """
    return _import_release_once(_release_ds_path(tmp_path_factory))


# The tracks whose features the real-data tests compute: every dance type, the shortest tracks and the ones whose
# findings are pinned (T-5 and T-7 do not fit their grid from its first beat, W-16 starts 4.57 beats early, R-3 half
# a beat off). 27 min of the release's 2.4 h of music: the features of all 47 tracks took CI about ten minutes of
# its two cores. benchmarks/start_offsets.py measures the whole release.
GRID_TRACKS = ("C-8", "C-4", "R-2", "R-3", "T-7", "T-5", "T-2", "W-30", "W-15", "W-16", "W-8", "W-26")


def _grids_path(cache) -> Path:
    return cache.mkdir("choreonet-release-grids-12") / "ds"


def _build_grids_once(root: Path, release_ds: Dataset) -> tuple[Dataset, object]:
    """The release with the detected grids of ``GRID_TRACKS`` at ``root``; what is done already is skipped."""
    from choreo.dataset.music.pipeline import run_features
    from choreo.dataset.recipes.choreonet import import_release
    from choreo.dataset.store import DatasetError

    root.parent.mkdir(parents=True, exist_ok=True)
    # the test workers (pytest-xdist) share the cache: one builds it while the others wait, then find it done
    with FileLock(str(root.parent / "build.lock")):
        if not root.exists():  # a first run: start from this run's import
            shutil.copytree(release_ds.root, root)
        try:
            import_release(RELEASE, root)
        except DatasetError:  # a copy left by an older toolkit: start again
            shutil.rmtree(root)
            import_release(RELEASE, root)
        ds = Dataset.open(root)
        return ds, run_features(ds, list(GRID_TRACKS), workers=2)


@pytest.fixture(scope="session")
def release_grids(release, release_ds, request, tmp_path_factory) -> Dataset:
    """The release with the detected grids of the tracks in ``GRID_TRACKS`` (and no other features).

    Extracting the features takes minutes, so the dataset is kept in pytest's cache between
    runs; the import and the feature run both skip what is done.
    """
    cache = getattr(request.config, "cache", None)
    root = _grids_path(cache) if cache else tmp_path_factory.mktemp("grids") / "ds"
    ds, s = _build_grids_once(root, release_ds)
    if s.failed or len(s.results) + len(s.cached) != len(GRID_TRACKS):
        done = len(s.results) + len(s.cached)
        pytest.fail(f"features of the release: {done} of {len(GRID_TRACKS)} tracks, failed: {s.failed}")
    return ds


def pytest_sessionstart(session) -> None:
    """The whole suite under pytest-xdist: the controller imports the release and extracts its grids before the
    workers start.

    Built inside a worker, the grids kept that worker busy for two to three minutes while every other worker that
    reached a real-data test waited on the lock, idle (a third of CI's time went to such waits). Here the feature
    run has both cores and nothing waits. A run of chosen tests (paths or ``-k``) builds only what its tests ask for.
    """
    config = session.config
    if os.environ.get("PYTEST_XDIST_WORKER") or not config.getoption("numprocesses", None):
        return
    if config.getoption("file_or_dir") or config.getoption("keyword") or not (RELEASE / "choreography").is_dir():
        return
    cache = getattr(config, "cache", None)
    release_ds = _import_release_once(_release_ds_path(config._tmp_path_factory))
    # the fast lane (-m "not slow ...") runs no test that uses the grids: building them would cost it minutes
    if cache is not None and "not slow" not in (config.getoption("markexpr") or ""):
        _build_grids_once(_grids_path(cache), release_ds)


# Markers that follow from what a test uses, so that no test file has to repeat them: the release makes a test
# realdata; the release's feature grids (minutes to build on a first run) or a Chromium page make it slow or browser.
_MARK_BY_FIXTURE = {"release": "realdata", "release_grids": "slow", "browser": "browser"}


def pytest_collection_modifyitems(config, items) -> None:
    for item in items:
        used = set(getattr(item, "fixturenames", ()))
        for fixture, mark in _MARK_BY_FIXTURE.items():
            if fixture in used:
                item.add_marker(mark)
        if item.get_closest_marker("browser"):
            item.add_marker("slow")  # a browser test is also slow: "not slow" alone leaves them out


def pytest_runtest_logreport(report) -> None:
    """``CHOREO_TEST_TIMELINE=FILE``: each phase of each test as a JSON line (worker, test, phase, start, stop), to
    see where a run's time goes across its workers."""
    path = os.environ.get("CHOREO_TEST_TIMELINE")
    if path and os.environ.get("PYTEST_XDIST_WORKER"):
        import json

        line = [os.environ["PYTEST_XDIST_WORKER"], report.nodeid, report.when, report.start, report.stop]
        with open(path, "a") as fh:
            fh.write(json.dumps(line) + "\n")
