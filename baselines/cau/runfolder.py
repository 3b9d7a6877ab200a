"""Run folders as untrusted input: found, read and checked before a model is built from them.

Runs are shared between people, so a run folder is read like any file from a stranger. ``run.json`` is read
bounded (:data:`MAX_RUN_JSON_BYTES`, a regular file: no FIFO or device behind a link), parsed strictly (no NaN, no
integer of thousands of digits) and checked against :data:`RUN_SCHEMA` (every field :func:`load_run
<choreo.baselines.cau.train.load_run>` and the commands use, with sizes bounded: an n-gram order or a vocabulary
size in the file cannot make the loader allocate gigabytes). The weights are checked against the configuration
before a model is allocated: :func:`check_weights` builds the model on PyTorch's ``meta`` device and compares every
tensor's name and shape with the safetensors header.

Symbolic links: a run folder that is a link is followed, by every command (``runs --search`` as ``retrain``,
``evaluate`` or ``predict`` given its path, and ``save_run``, which writes where the link points); a folder reached
twice through links is listed once, and a link loop ends the walk there.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

from choreo.dataset.exchange.checks import json_path, schema_problem, short, strict_json
from choreo.dataset.store import DatasetError, open_regular, read_regular

MAX_RUN_JSON_BYTES = 64 << 20
MAX_WEIGHTS_BYTES = 2 << 30
MAX_SEARCHED_DIRS = 100_000  # folders one `runs --search` walks at most

_INT = {"type": "integer", "minimum": -1, "maximum": 100_000}
_SETTING = {
    "anyOf": [
        _INT,
        {"type": ["number", "string", "boolean", "null"], "maxLength": 200},
        {"type": "array", "maxItems": 64, "items": {"anyOf": [_INT, {"type": ["number", "string"], "maxLength": 200}]}},
    ]
}
_NAMES = {"type": "array", "maxItems": 100_000, "items": {"type": "string", "maxLength": 200}}
_NGRAM_STATE = {
    "type": ["object", "null"],
    "required": ["sequences", "start_beat"],
    "properties": {
        "sequences": {
            "type": "object",
            "additionalProperties": {"type": "array", "maxItems": 100_000, "items": _NAMES},
        },
        "start_beat": {"type": "object", "additionalProperties": _INT},
    },
}
RUN_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": [
        "format",
        "kind",
        "model_config",
        "train_config",
        "vocab",
        "split",
        "tempo",
        "manifest_checksum",
        "best_epoch",
        "train_s",
    ],
    "properties": {
        "format": {"type": "integer"},
        "kind": {"type": "string", "maxLength": 40},
        "model_config": {
            "type": "object",
            "properties": {
                "order": {"type": "integer", "minimum": 1, "maximum": 10},
                "members": {"type": "integer", "minimum": 1, "maximum": 64},
            },
            "additionalProperties": _SETTING,
        },
        "train_config": {"type": "object", "additionalProperties": _SETTING},
        "vocab": {
            "type": "object",
            "required": ["tokens", "dance_type", "beats"],
            "properties": {
                "tokens": _NAMES,
                "dance_type": {
                    "type": "object",
                    "additionalProperties": {"type": ["string", "null"], "maxLength": 200},
                },
                "beats": {
                    "type": "object",
                    "additionalProperties": {"type": "integer", "minimum": 0, "maximum": 10_000},
                },
            },
        },
        "split": {
            "type": "object",
            "required": ["train", "valid", "test", "seed"],
            "properties": {
                "train": _NAMES,
                "valid": _NAMES,
                "test": _NAMES,
                "seed": {"type": "integer", "minimum": 0, "maximum": 2**63},
                "fold": {"type": ["integer", "null"], "minimum": 0, "maximum": 10_000},
                "n_folds": {"type": ["integer", "null"], "minimum": 0, "maximum": 10_000},
                "notes": {"type": "array", "maxItems": 1000, "items": {"type": "string", "maxLength": 10_000}},
                "dance_types": _NAMES,
            },
        },
        "tempo": {
            "type": "object",
            "additionalProperties": {"type": "array", "minItems": 2, "maxItems": 2, "items": {"type": "number"}},
        },
        "manifest_checksum": {"type": ["string", "null"], "maxLength": 200},
        "best_epoch": {"type": ["number", "null"], "minimum": -1, "maximum": 1e9},
        "train_s": {"type": ["number", "null"], "minimum": 0, "maximum": 1e12},
        "ngram_state": _NGRAM_STATE,
        "lm_state": _NGRAM_STATE,
        "lm_weight": {"type": ["number", "null"]},
        "selection": {"type": ["array", "null"], "maxItems": 10_000},
        "trained_on": {
            "type": ["array", "null"],
            "maxItems": 1_000_000,
            "items": {
                "type": "object",
                "required": ["choreography_id", "revision"],
                "properties": {
                    "choreography_id": {"type": "string", "maxLength": 200},
                    "revision": {"type": "integer", "minimum": 0, "maximum": 2**31},
                    "approved_by": {"type": ["string", "null"], "maxLength": 200},
                },
            },
        },
        "dataset_revision": {"type": ["integer", "null"], "minimum": 0, "maximum": 2**53},
        "dataset_path": {"type": ["string", "null"], "maxLength": 4096},
        "scores": {  # none, or at least the two BLEU-4 figures `runs` shows
            "anyOf": [
                {"type": "null"},
                {"type": "object", "maxProperties": 0},
                {
                    "type": "object",
                    "required": ["bleu4_steps", "bleu4_waits"],
                    "properties": {"bleu4_steps": {"type": "number"}, "bleu4_waits": {"type": "number"}},
                },
            ]
        },
    },
}
"""What ``run.json`` must hold: the fields and types save_run writes, sizes bounded."""


def read_meta(path: Path) -> dict[str, Any]:
    """``run.json`` read, parsed strictly and checked against :data:`RUN_SCHEMA`; DatasetError naming the field."""
    from choreo import schemas

    try:
        text = read_regular(path, MAX_RUN_JSON_BYTES, "run file").decode("utf-8")
    except OSError as exc:
        raise DatasetError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not a readable run file (not UTF-8: {exc.reason} at byte {exc.start})") from None
    ck = strict_json(text, f"{path}: not a readable run file:")
    if not isinstance(ck, dict):
        raise DatasetError(f"{path}: not a run of this toolkit (a JSON {type(ck).__name__}, not an object)")
    errors = sorted(schemas.validator(RUN_SCHEMA).iter_errors(ck), key=lambda e: [str(p) for p in e.absolute_path])
    if errors:
        e = errors[0]
        raise DatasetError(f"{path}: not a run of this toolkit: {json_path(e.absolute_path)}: {schema_problem(e)}")
    return ck


def check_weights(weights: Path, model_builder: Any) -> None:
    """Refuse weights that are not a regular file of at most :data:`MAX_WEIGHTS_BYTES`, or whose tensors' names and
    shapes differ from the model ``model_builder()`` builds (built on the ``meta`` device: nothing allocated)."""
    import torch
    from safetensors import safe_open

    with open_regular(weights, MAX_WEIGHTS_BYTES, "weights file"):
        pass
    with torch.device("meta"):
        want = {k: tuple(v.shape) for k, v in model_builder().state_dict().items()}
    with safe_open(str(weights), framework="pt") as f:
        got = {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}
    if want != got:
        diff = sorted(set(want) ^ set(got)) or sorted(k for k in want if want[k] != got[k])
        k = diff[0]
        raise DatasetError(
            f"{weights}: the weights do not fit the run's model configuration ({len(diff)} tensor(s) differ, e.g. "
            f"{short(k, 60)}: {got.get(k, 'missing')} in the file, {want.get(k, 'none')} in the model)"
        )


def run_files(root: Path) -> Iterator[Path]:
    """Every ``run.json`` under ``root`` in sorted order, links to folders followed, each real folder once."""
    seen: set[tuple[int, int]] = set()
    n = 0
    for here, dirs, files in os.walk(root, followlinks=True):
        try:
            st = os.stat(here)
        except OSError:
            dirs[:] = []
            continue
        if (st.st_dev, st.st_ino) in seen:  # reached again through a link (or a loop): walked already
            dirs[:] = []
            continue
        seen.add((st.st_dev, st.st_ino))
        n += 1
        if n > MAX_SEARCHED_DIRS:
            raise DatasetError(f"{root}: more than {MAX_SEARCHED_DIRS} folders under it; search a narrower folder")
        dirs.sort()
        if "run.json" in files:
            yield Path(here) / "run.json"


@dataclass(frozen=True)
class Found:
    """One run folder found: its run (trained on the dataset asked about), or why it cannot be read."""

    path: Path
    run: Any = None  # a train.Run
    problem: str | None = None


def survey(ds: Any, roots: list[Path]) -> list[Found]:
    """The runs under ``roots`` trained on ``ds`` (newest dataset revision first), then every run folder that could
    not be read, with its reason (whichever dataset it was for: that is what cannot be read)."""
    from choreo.baselines.cau.train import load_run

    here = str(Path(ds.root).resolve())
    good, broken = [], []
    for root in roots:
        if not Path(root).is_dir():
            raise DatasetError(f"{root}: no such folder to search for runs")
        for p in run_files(Path(root)):
            try:
                run = load_run(p.parent)
            except DatasetError as exc:
                broken.append(Found(p.parent, problem=str(exc)))
                continue
            if run.dataset_path == here:
                good.append(Found(p.parent, run))
    good.sort(key=lambda f: (-(f.run.dataset_revision or 0), str(f.path)))
    return good + broken


def check_retrain_input(ds: Any, run_dir: Path) -> None:
    """Everything ``retrain`` needs of its input run, checked before it trains or writes: the run loads whole, and
    one of its held-out tracks has an approved dance with features in ``ds`` (the comparison after training scores
    both runs there)."""
    from choreo.baselines.cau.data import build_vocabulary, load_corpus
    from choreo.baselines.cau.train import load_run

    run = load_run(run_dir)
    dances, _, _ = load_corpus(ds, build_vocabulary(ds), include=())
    held = set(run.split.test)
    if not any(d.has_music and d.track_id in held for d in dances):
        raise DatasetError(
            f"{run_dir}: none of the run's held-out tracks ({', '.join(sorted(held)[:10]) or 'none'}) has an "
            f"approved dance with features in {ds.root} to compare the runs on; nothing trained or written"
        )
