"""A study folder on disk: the study file, the raters' sessions and their ratings (the only module here that
touches files).

``study.json`` is written once, atomically, by ``choreo study create``. ``sessions.jsonl`` and
``ratings.jsonl`` grow by appends: each line is one JSON object, written whole with one ``write``
under the study's lock (:data:`LOCK_NAME`, a ``filelock`` as the dataset's writers use) and fsynced
before the call returns, so a rating the page has acknowledged survives a closed tab, a killed
server or a power cut. A line cut short by a crash mid-write (no newline at its end) is dropped
when the file is next appended to, and skipped when it is read.

Every read goes through the schema first (``schemas/study*.schema.json``), then the meaning
(trials that name known songs and systems, ratings of known trials, no duplicate); a problem
raises a :class:`StudyError` naming the file, the record and what to do (exit code 2).
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import cast

from filelock import FileLock, Timeout

from choreo.baselines.study.design import (
    SCALES,
    SCORE_MAX,
    SCORE_MIN,
    Rating,
    Session,
    Song,
    Study,
    System,
    Trial,
    rater_order,
    rater_seed,
    rating_problem,
)
from choreo.dataset.store import ConflictError, DatasetError, atomic_write_bytes, utc_now
from choreo.schemas import validator

STUDY_FILE = "study.json"
RATINGS_FILE = "ratings.jsonl"
SESSIONS_FILE = "sessions.jsonl"
VIDEO_DIR = "videos"
LOCK_NAME = ".study.lock"
LOCK_TIMEOUT_S = 30.0
MAX_STUDY_BYTES = 16 << 20
CSV_COLUMNS = ("rater", "trial", "scale", "score")


class StudyError(DatasetError):
    """A study folder, rating or ratings file the toolkit cannot use (exit code 2); nothing was written."""


def _schema_problems(schema: str, obj: object) -> list[str]:
    return [
        f"{'/'.join(str(p) for p in e.absolute_path) or '(top)'}: {e.message}"
        for e in sorted(validator(schema).iter_errors(obj), key=lambda e: list(map(str, e.absolute_path)))
    ]


def study_to_json(study: Study) -> dict:
    return {
        "format": "choreo-study",
        "format_version": 1,
        "name": study.name,
        "created_at": study.created_at,
        "dataset": study.dataset,
        "dataset_revision": study.dataset_revision,
        "seed": study.seed,
        "reference": study.reference,
        "anchor": study.anchor,
        "scales": [asdict(s) for s in SCALES],
        "score_range": [SCORE_MIN, SCORE_MAX],
        "systems": [asdict(s) for s in study.systems],
        "songs": [asdict(s) for s in study.songs],
        "trials": [asdict(t) | {"notes": list(t.notes)} for t in study.trials],
        "render": study.render,
    }


def study_from_json(obj: object, where: str) -> Study:
    """The study in ``obj`` (as read from ``where``): schema first, then meaning."""
    problems = _schema_problems("study", obj)
    if problems:
        raise StudyError(f"{where}: breaks schemas/study.schema.json: " + "; ".join(problems[:5]))
    obj = cast(dict, obj)  # the schema says it is an object
    study = Study(
        name=obj["name"],
        created_at=obj["created_at"],
        dataset=obj.get("dataset", ""),
        dataset_revision=obj.get("dataset_revision", 0),
        seed=obj["seed"],
        systems=tuple(System(**s) for s in obj["systems"]),
        songs=tuple(Song(**s) for s in obj["songs"]),
        trials=tuple(Trial(**(t | {"notes": tuple(t.get("notes", ()))})) for t in obj["trials"]),
        render=obj.get("render", {}),
        reference=obj["reference"],
        anchor=obj.get("anchor"),
    )
    problem = study_problem(study)
    if problem:
        raise StudyError(f"{where}: {problem}")
    return study


def study_problem(study: Study) -> str | None:
    """What contradicts itself in ``study`` (ids used twice, trials of unknown songs or systems), or None."""
    systems, songs = [s.system for s in study.systems], [s.song for s in study.songs]
    for what, names in (("system", systems), ("song", songs), ("trial", [t.trial for t in study.trials])):
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            return f"{what} {dup[0]!r} is listed twice"
    if study.reference not in systems:
        return f"the reference {study.reference!r} is not one of the systems {systems}"
    if study.anchor is not None and study.anchor not in systems:
        return f"the anchor {study.anchor!r} is not one of the systems {systems}"
    seen: set[tuple[str, str]] = set()
    for t in study.trials:
        if t.song not in songs:
            return f"trial {t.trial}: song {t.song!r} is not one of the study's songs"
        if t.system not in systems:
            return f"trial {t.trial}: system {t.system!r} is not one of the study's systems"
        if (t.song, t.blind) in seen:
            return f"trial {t.trial}: letter {t.blind} is used twice for song {t.song}"
        seen.add((t.song, t.blind))
    return None


def write_study(folder: Path, study: Study) -> Path:
    """Write ``study.json`` into ``folder`` (atomically); its path."""
    problem = study_problem(study)
    if problem:
        raise StudyError(f"{folder}: {problem}")
    path = Path(folder) / STUDY_FILE
    atomic_write_bytes(path, (json.dumps(study_to_json(study), indent=1) + "\n").encode("utf-8"))
    return path


def read_study(folder: Path, check_videos: bool = True) -> Study:
    """The study in ``folder``; with ``check_videos`` a missing video is an error (the page would show a blank)."""
    folder = Path(folder)
    path = folder / STUDY_FILE
    if not path.is_file():
        raise StudyError(f"{folder}: no {STUDY_FILE}; make a study with 'choreo study create'")
    if path.stat().st_size > MAX_STUDY_BYTES:
        raise StudyError(f"{path}: {path.stat().st_size} bytes is too large for a study file")
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StudyError(f"{path}: not JSON ({exc})") from None
    study = study_from_json(obj, str(path))
    if check_videos:
        missing = [t for t in study.trials if not (folder / t.video).is_file()]
        if missing:
            shown = ", ".join(f"{t.trial} ({t.video})" for t in missing[:5])
            raise StudyError(
                f"{folder}: {len(missing)} of {len(study.trials)} trials have no video: {shown}; make the study "
                "again with 'choreo study create' (or copy its videos/ folder along)"
            )
    return study


def video_path(folder: Path, trial: Trial) -> Path:
    return Path(folder) / trial.video


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    lock = FileLock(str(Path(folder) / LOCK_NAME), is_singleton=True)
    try:
        lock.acquire(timeout=LOCK_TIMEOUT_S)
    except Timeout:
        raise ConflictError(f"{folder}: another writer has held the study's lock for {LOCK_TIMEOUT_S:.0f} s") from None
    try:
        yield
    finally:
        lock.release()


def _read_lines(path: Path, schema: str) -> list[dict]:
    """The JSON lines of ``path`` that are whole (a last line without its newline was cut short by a crash)."""
    if not path.is_file():
        return []
    data = path.read_bytes()
    lines = data.split(b"\n")
    whole = lines[:-1]  # after the last newline: empty, or a torn line
    out = []
    for n, line in enumerate(whole, 1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise StudyError(f"{path}: line {n} is not JSON ({exc}); remove or mend that line") from None
        problems = _schema_problems(schema, obj)
        if problems:
            raise StudyError(f"{path}: line {n} breaks schemas/{schema}.schema.json: {problems[0]}")
        out.append(obj)
    return out


def _append_lines(path: Path, objs: list[dict]) -> None:
    """Append whole lines (one write), dropping a torn tail first; fsynced before returning. Call under the lock."""
    payload = b"".join((json.dumps(o, ensure_ascii=False) + "\n").encode("utf-8") for o in objs)
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o666)
    try:
        size = os.fstat(fd).st_size
        if size:
            tail = os.pread(fd, min(size, 1 << 16), max(0, size - (1 << 16)))
            if not tail.endswith(b"\n"):
                cut = tail.rfind(b"\n")
                os.ftruncate(fd, size - (len(tail) - cut - 1))
        os.write(fd, payload)
        os.fsync(fd)
    finally:
        os.close(fd)


def read_ratings(folder: Path, study: Study) -> list[Rating]:
    """Every rating given so far, in the order given; a rating of an unknown trial or a duplicate is an error."""
    path = Path(folder) / RATINGS_FILE
    out: list[Rating] = []
    seen: set[tuple[str, str, str]] = set()
    for n, obj in enumerate(_read_lines(path, "study_rating"), 1):
        r = Rating(**obj)
        problem = rating_problem(study, r)
        if problem is None and r.key in seen:
            problem = f"rater {r.rater!r} rated trial {r.trial} on {r.scale} twice"
        if problem:
            raise StudyError(f"{path}: rating {n}: {problem}")
        seen.add(r.key)
        out.append(r)
    return out


def _check_new(study: Study, ratings: list[Rating], existing: list[Rating], where: str, first: int) -> None:
    seen = {r.key for r in existing}
    for n, r in enumerate(ratings, first):
        problem = rating_problem(study, r)
        if problem is None and r.key in seen:
            problem = f"rater {r.rater!r} has already rated trial {r.trial} on {r.scale}; a rating is given once"
        if problem:
            raise StudyError(f"{where} {n}: {problem}; nothing was written")
        seen.add(r.key)


def append_ratings(folder: Path, study: Study, ratings: list[Rating], where: str = "rating", first: int = 1) -> None:
    """Append ``ratings`` (all or none: checked first, then one write), each stamped with the time if it has none.

    ``where`` and ``first`` name the ratings in a message: ``rating 1``, or ``FILE.csv: line 2``."""
    folder = Path(folder)
    stamped = [r if r.at else Rating(**(asdict(r) | {"at": utc_now()})) for r in ratings]
    with _locked(folder):
        _check_new(study, stamped, read_ratings(folder, study), where, first)
        _append_lines(folder / RATINGS_FILE, [asdict(r) for r in stamped])


def read_sessions(folder: Path, study: Study) -> dict[str, Session]:
    """The raters' sessions by rater (the first line of a rater is theirs; later ones are ignored)."""
    out: dict[str, Session] = {}
    for obj in _read_lines(Path(folder) / SESSIONS_FILE, "study_session"):
        s = Session(rater=obj["rater"], consent_at=obj["consent_at"], seed=obj["seed"], order=tuple(obj["order"]))
        unknown = set(s.order) - {t.trial for t in study.trials}
        if unknown:
            raise StudyError(f"{folder / SESSIONS_FILE}: rater {s.rater!r}'s order names unknown trials {unknown}")
        out.setdefault(s.rater, s)
    return out


def start_session(folder: Path, study: Study, rater: str) -> Session:
    """The rater's session: theirs if they started one (resumed, same order), else a new one, written now."""
    rater = rater.strip()
    if not rater:
        raise StudyError("a rater needs a name")
    folder = Path(folder)
    with _locked(folder):
        have = read_sessions(folder, study).get(rater)
        if have is not None:
            return have
        seed = rater_seed(study.seed, rater)
        s = Session(rater=rater, consent_at=utc_now(), seed=seed, order=tuple(rater_order(study, seed)))
        _append_lines(folder / SESSIONS_FILE, [asdict(s) | {"order": list(s.order)}])
    return s


def read_ratings_csv(path: Path, study: Study) -> list[Rating]:
    """Ratings collected elsewhere: a CSV with columns rater, trial, scale, score (checked, not yet stored)."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.DictReader(fh))
            header = rows[0].keys() if rows else []
    except UnicodeDecodeError as exc:
        raise StudyError(f"{path}: not UTF-8 text ({exc})") from None
    except csv.Error as exc:
        raise StudyError(f"{path}: not a CSV file ({exc})") from None
    if not rows:
        raise StudyError(f"{path}: no ratings (a CSV with columns {', '.join(CSV_COLUMNS)} and a row per rating)")
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise StudyError(f"{path}: no column {', '.join(missing)}; the columns are {', '.join(CSV_COLUMNS)}")
    out = []
    for n, row in enumerate(rows, 2):  # line 1 is the header
        text = (row["score"] or "").strip()
        try:
            score = int(text)
        except ValueError:
            try:
                as_float = float(text)
            except ValueError:
                raise StudyError(f"{path}: line {n}: score {text!r} is not a number; nothing was written") from None
            score = int(as_float) if as_float.is_integer() else as_float  # type: ignore[assignment]
        r = Rating(
            rater=(row["rater"] or "").strip(),
            trial=(row["trial"] or "").strip(),
            scale=(row["scale"] or "").strip(),
            score=score,
            source=path.name,
        )
        problem = rating_problem(study, r)
        if problem:
            raise StudyError(f"{path}: line {n}: {problem}; nothing was written")
        out.append(r)
    return out


def import_ratings(folder: Path, study: Study, csv_path: Path) -> int:
    """Add the ratings of ``csv_path`` to the study (all or none); how many."""
    ratings = read_ratings_csv(csv_path, study)
    append_ratings(folder, study, ratings, where=f"{csv_path}: line", first=2)
    return len(ratings)
