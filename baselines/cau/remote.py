"""The protocol's folds trained on a Dask cluster (``choreo crossval cau --cluster``).

:func:`fold_mapper` is a ``map_folds`` for :func:`choreo.baselines.cau.protocol.crossval`: every fold
of a model trains at once on the cluster's workers, which read the dataset at its path (a
shared filesystem); generation, scoring and the output files stay in the calling process.
A trained run comes back as the files :func:`choreo.baselines.cau.train.save_run` writes (JSON and
safetensors), not as a pickled model: the same data-only form a run is shared in, and one
that every model kind has (a fitted n-gram holds caches that do not pickle).
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from choreo.baselines.cau.data import Dance
from choreo.baselines.cau.protocol import MapFolds
from choreo.baselines.cau.train import RUN_FILE, WEIGHTS_FILE, Run, TrainConfig, load_run, save_run

if TYPE_CHECKING:
    from choreo.dataset.cluster import Cluster

HISTORY_FILE = "history.json"  # written by save_run; load_run leaves the history out


def pack_run(run: Run) -> dict[str, bytes]:
    """The run as the bytes of its saved files."""
    with tempfile.TemporaryDirectory(prefix="choreo-run-") as tmp:
        save_run(run, Path(tmp))
        return {
            name: (Path(tmp) / name).read_bytes()
            for name in (RUN_FILE, WEIGHTS_FILE, HISTORY_FILE)
            if (Path(tmp) / name).is_file()
        }


def unpack_run(files: dict[str, bytes]) -> Run:
    """The run back from :func:`pack_run`'s bytes, with its training history."""
    with tempfile.TemporaryDirectory(prefix="choreo-run-") as tmp:
        for name, data in files.items():
            (Path(tmp) / name).write_bytes(data)
        run = load_run(Path(tmp))
    run.history = json.loads(files[HISTORY_FILE])
    return run


def _train_packed(
    fn: Callable[[TrainConfig], tuple[Run, list[Dance]]], tc: TrainConfig
) -> tuple[dict[str, bytes], list[Dance]]:
    run, test = fn(tc)
    return pack_run(run), test


def fold_mapper(cluster: Cluster) -> MapFolds:
    """A ``map_folds`` that trains the given folds on ``cluster``'s workers; (run, held-out dances) in fold order."""

    def map_folds(fn, configs):
        configs = list(configs)
        labels = [f"train-{tc.model}-fold{tc.fold}" for tc in configs]
        for files, test in cluster.map_ordered(partial(_train_packed, fn), configs, labels):
            yield unpack_run(files), test

    return map_folds
