"""Predicting dances for many music files at once (``choreo predict RUN FOLDER|FILE...``), locally or on a cluster.

Each file goes through :func:`choreo.baselines.cau.predict.predict_file` as a single
``choreo predict`` would, so a file's dance is the same whichever way it ran. On a
cluster (:mod:`choreo.dataset.cluster`) every worker loads the run from its directory (a
path every worker can reach) and reads the music from a path or an fsspec URL;
the predictions come back here. A file that fails is reported with the worker
it failed on, and the others go on.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING

from tqdm import tqdm

from choreo.baselines.cau.predict import Prediction, predict_file
from choreo.dataset.store import DatasetError

if TYPE_CHECKING:
    from choreo.dataset.cluster import Cluster

MUSIC_SUFFIXES = (".mp3", ".wav", ".flac", ".ogg")


@dataclass
class FileOutcome:
    music: str  # the path or URL as given
    prediction: Prediction | None
    error: str = ""
    worker: str = ""  # the cluster worker that ran it (empty in a local run)

    @property
    def ok(self) -> bool:
        return self.prediction is not None


def is_url(where: str) -> bool:
    return "://" in where


def music_files(items: list[str]) -> list[str]:
    """Paths and URLs to predict for: folders are replaced by their music files (by name, not recursive)."""
    out: list[str] = []
    for item in items:
        if is_url(item):
            out.append(item)
            continue
        p = Path(item)
        if p.is_dir():
            found = sorted(str(f) for f in p.iterdir() if f.is_file() and f.suffix.lower() in MUSIC_SUFFIXES)
            if not found:
                raise DatasetError(f"{p}: no music files ({', '.join(MUSIC_SUFFIXES)}) in this folder")
            out += found
        elif p.is_file():
            out.append(str(p))
        else:
            raise DatasetError(f"{p}: no such music file or folder")
    return out


def _predict_one(run_dir: Path, dance_type: str, options: dict, music: str) -> Prediction:
    """One file, where it runs: a URL is copied to a temporary file first (the decoder reads files)."""
    if not is_url(music):
        return predict_file(run_dir, Path(music), dance_type, **options)
    import fsspec

    with tempfile.TemporaryDirectory(prefix="choreo-music-") as tmp:
        local = Path(tmp) / (PurePosixPath(music.split("://", 1)[1]).name or "music")
        try:
            with fsspec.open(music, "rb") as src:
                local.write_bytes(src.read())
        except (OSError, ValueError, ImportError) as exc:
            raise DatasetError(f"{music}: cannot be read here ({type(exc).__name__}: {exc})") from None
        try:
            return predict_file(run_dir, local, dance_type, **options)
        except DatasetError as exc:
            raise DatasetError(str(exc).replace(str(local), music)) from None


def predict_many(
    run_dir: Path,
    music: list[str],
    dance_type: str,
    cluster: Cluster | None = None,
    show_progress: bool = False,
    on_outcome: Callable[[FileOutcome], None] | None = None,
    **options,
) -> list[FileOutcome]:
    """Predict for every file (``options`` as :func:`predict_file` takes them, less ``into``); outcomes in the files'
    order."""
    if cluster is not None and options.get("into"):
        raise DatasetError(
            "--into writes to a dataset, which only this process does, not the cluster's workers: "
            "add the music with 'choreo track-add' and 'choreo features --cluster', or predict --into without --cluster"
        )
    task = partial(_predict_one, Path(run_dir).resolve(), dance_type, options)
    outcomes: list[FileOutcome | None] = [None] * len(music)
    bar = tqdm(total=len(music), desc="predict", unit="file", disable=not show_progress)
    try:
        if cluster is None:
            done = (_local(task, i, m) for i, m in enumerate(music))
        else:
            done = (
                (o.index, FileOutcome(music[o.index], o.value, o.error, o.worker))
                for o in cluster.map_unordered(task, music, labels=[f"predict-{Path(m).name}" for m in music])
            )
        for i, out in done:
            outcomes[i] = out
            if on_outcome:
                on_outcome(out)
            bar.set_postfix_str(Path(out.music).name + ("" if out.ok else " FAILED"))
            bar.update()
    finally:
        bar.close()
    return outcomes


def _local(task, i: int, music: str) -> tuple[int, FileOutcome]:
    try:
        return i, FileOutcome(music, task(music))
    except DatasetError as exc:  # a bad file is reported; the others go on
        return i, FileOutcome(music, None, str(exc))
