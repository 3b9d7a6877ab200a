"""The ChoreoNet release (Ye et al., ACM MM 2020): read it into a dataset and write it back.

Release layout (see ``../shared/choreonet/FORMAT.md``)::

    choreography/{C,R,T,W}.json   dances: name, dance_type, dance_id, start_pos, end_pos (25 fps), movements, durations
    movement_interval.csv         CAU -> C3D clip: c3d_file, movement_tag, fake_start_frame, fake_end_frame,
    start_frame, end_frame, beats
    music/<type>/<dance_id>.mp3
    raw_c3d/<name>.c3d

Import checks the whole source before it writes anything: malformed files stop
it with :class:`~choreo.dataset.store.DatasetError` (exit code 2) naming the file and
record. Absent music and C3D files are recorded (rows with null checksums and an
``import_report`` in the manifest) and do not stop it. Re-running it skips files
whose checksum is already known and dances whose content is unchanged; a dance
that changed in the source gets a new revision.

Export writes the release format back: same dances, movements, durations,
positions and CSV rows, in the release's byte format (``json.dumps`` arrays,
CRLF CSV).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import shutil
import stat
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jsonschema
import pandas as pd
from tqdm import tqdm

from choreo import schemas
from choreo.dataset.choreography import StepSpec, latest, make_steps
from choreo.dataset.media import AudioInfo, MediaError, probe_audio
from choreo.dataset.records import (
    DANCE_TYPES,
    NO_MOTION_TOKENS,
    SPECIAL_TOKENS,
    C3dFile,
    Cau,
    Choreography,
    Clip,
    Track,
)
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import (
    MANIFEST_NAME,
    ConflictError,
    Dataset,
    DatasetError,
    atomic_write_bytes,
    check_file_name,
    file_kind,
    inside,
    open_regular,
    printable,
    read_regular,
    sha256_file,
    share_like_open,
    utc_now,
)
from choreo.dataset.timebase import RELEASE_MOCAP_FPS, music_frame_to_s, s_to_music_frame

RELEASE_ANNOTATOR = "choreonet-release"
CSV_COLUMNS = ["c3d_file", "movement_tag", "fake_start_frame", "fake_end_frame", "start_frame", "end_frame", "beats"]
CAU_NAME = re.compile(r"^([CRTW])-(\d+)-(\d+)$")


@dataclass
class ReleaseDance:
    order: int
    name: str
    dance_type: str
    dance_id: int
    start_pos: int
    end_pos: int
    movements: list[str]
    durations: list[int]


@dataclass
class ReleaseClip:
    row: int  # 1-based data row
    c3d_file: str
    movement_tag: str
    fake_start_frame: float
    fake_end_frame: float
    start_frame: float
    end_frame: float
    beats: int | None


@dataclass
class Release:
    dances: list[ReleaseDance]
    clips: list[ReleaseClip]
    missing: list[str] = field(default_factory=list)


# -- reading the release -----------------------------------------------------------

MAX_JSON_BYTES = 64 << 20  # the release's JSON files are about 100 kB each
MAX_CSV_BYTES = 64 << 20  # movement_interval.csv is about 30 kB
MAX_MEDIA_BYTES = 2 << 30  # one MP3 or C3D file


class Source:
    """The release directory as the importer may read it: regular files inside it only.

    A link that leads out of the release is refused unless ``follow_links`` (the
    command's ``--follow-links``); FIFOs, devices and directories are refused
    without being opened for reading, so nothing blocks and nothing outside is copied.
    """

    def __init__(self, root: Path, follow_links: bool = False):
        self.root = Path(root)
        self.real_root = self.root.resolve()
        self.follow_links = follow_links

    def file(self, rel: str) -> Path | None:
        """The path of ``rel`` if it is a readable regular file; None when absent."""
        p = self.root / rel
        if not os.path.lexists(p):
            return None
        real = p.resolve()
        if not real.is_relative_to(self.real_root) and not self.follow_links:
            raise DatasetError(
                f"{p}: is a link to {printable(str(real))}, outside the release {self.root}; "
                "only files inside the release are read (pass --follow-links to read it anyway)"
            )
        try:
            st = os.stat(real)
        except FileNotFoundError:
            raise DatasetError(f"{p}: is a broken link (to {printable(str(real))})") from None
        if not stat.S_ISREG(st.st_mode):
            raise DatasetError(f"{p}: is {file_kind(st.st_mode)}, expected a regular file; only regular files are read")
        if st.st_size > MAX_MEDIA_BYTES:
            raise DatasetError(
                f"{p}: {st.st_size} bytes is over the limit of {MAX_MEDIA_BYTES} bytes for one file of the release"
            )
        return p

    def read(self, rel: str, max_bytes: int, what: str) -> bytes | None:
        p = self.file(rel)
        return None if p is None else read_regular(p, max_bytes, what)


def _loads(path: Path, data: bytes):
    try:
        return json.loads(data.decode("utf-8"))
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except RecursionError:
        raise DatasetError(f"{path}: JSON nested too deeply to be a list of dances") from None
    except ValueError as exc:  # e.g. an integer of thousands of digits
        raise DatasetError(f"{path}: not usable JSON ({str(exc)[:120]})") from None


def read_dances(path: Path, dance_type: str, data: bytes | None = None) -> list[ReleaseDance]:
    raw = _loads(path, read_regular(path, MAX_JSON_BYTES, "JSON file") if data is None else data)
    if not isinstance(raw, list):
        raise DatasetError(f"{path}: expected a JSON array of dances, got {type(raw).__name__}")
    validator = jsonschema.Draft202012Validator(schemas.load("choreonet_dance"))
    out = []
    for i, rec in enumerate(raw):
        label = f"record {i}" + (
            f" ({printable(rec.get('name'))[:80]})"
            if isinstance(rec, dict) and isinstance(rec.get("name"), str)
            else ""
        )
        errors = sorted(validator.iter_errors(rec), key=lambda e: list(e.absolute_path))
        if errors:
            e = errors[0]
            where = "/".join(str(p) for p in e.absolute_path) or "(record)"
            raise DatasetError(
                f"{path}: {label}: field '{printable(where)[:80]}': {printable(e.message)[:300]} "
                "(schemas/choreonet_dance.schema.json)"
            )
        # JSON Schema counts 7.0 as an integer; the dataset stores them as integers.
        rec = {
            **rec,
            **{k: int(rec[k]) for k in ("dance_id", "start_pos", "end_pos")},
            "durations": [int(b) for b in rec["durations"]],
        }
        if rec["dance_type"] != dance_type:
            raise DatasetError(
                f"{path}: {label}: dance_type is '{rec['dance_type']}' but the file holds type '{dance_type}' dances"
            )
        if len(rec["movements"]) != len(rec["durations"]):
            raise DatasetError(
                f"{path}: {label}: {len(rec['movements'])} movements but {len(rec['durations'])} durations; they must "
                "pair up"
            )
        if rec["end_pos"] <= rec["start_pos"]:
            raise DatasetError(f"{path}: {label}: end_pos {rec['end_pos']} is not after start_pos {rec['start_pos']}")
        out.append(
            ReleaseDance(
                i,
                rec["name"],
                rec["dance_type"],
                rec["dance_id"],
                rec["start_pos"],
                rec["end_pos"],
                list(rec["movements"]),
                list(rec["durations"]),
            )
        )
    return out


def _number(path: Path, row: int, column: str, text: str, allow_empty: bool = False) -> float | None:
    if text.strip() == "":
        if allow_empty:
            return None
        raise DatasetError(f"{path}: row {row}: column '{column}' is empty")
    try:
        value = float(text)
    except ValueError:
        raise DatasetError(
            f"{path}: row {row}: column '{column}' is {printable(repr(text))[:80]}, not a number"
        ) from None
    if not math.isfinite(value):
        raise DatasetError(f"{path}: row {row}: column '{column}' is {printable(repr(text))[:80]}, not a finite number")
    return value


MAX_CLIP_BEATS = 10_000


def read_intervals(path: Path, data: bytes | None = None) -> list[ReleaseClip]:
    try:
        text = (read_regular(path, MAX_CSV_BYTES, "CSV file") if data is None else data).decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise DatasetError(f"{path}: not valid CSV ({exc})") from None
    if not rows or rows[0] != CSV_COLUMNS:
        got = rows[0] if rows else []
        raise DatasetError(f"{path}: header is {printable(str(got))[:300]}, expected {CSV_COLUMNS}")
    out = []
    for i, cells in enumerate(rows[1:], start=1):
        if not cells:
            continue
        if len(cells) != len(CSV_COLUMNS):
            raise DatasetError(f"{path}: row {i}: {len(cells)} cells, expected {len(CSV_COLUMNS)}")
        c3d, tag = cells[0].strip(), cells[1].strip()
        if not c3d or not tag:
            raise DatasetError(f"{path}: row {i}: c3d_file and movement_tag must not be empty")
        fs, fe, s, e = (_number(path, i, CSV_COLUMNS[k], cells[k]) for k in (2, 3, 4, 5))
        beats = _number(path, i, "beats", cells[6], allow_empty=True)
        if beats is not None and (beats < 1 or beats > MAX_CLIP_BEATS or not float(beats).is_integer()):
            raise DatasetError(
                f"{path}: row {i} ({printable(tag)}): beats is {printable(repr(cells[6]))}; it must be a whole number "
                f"from 1 to {MAX_CLIP_BEATS}"
            )
        if s < 0 or e < 0:
            raise DatasetError(f"{path}: row {i} ({printable(tag)}): frame range [{cells[4]}, {cells[5]}) is negative")
        if e <= s:
            raise DatasetError(
                f"{path}: row {i} ({printable(tag)}): frame range [{cells[4]}, {cells[5]}) is empty or reversed; "
                "end_frame must be after start_frame"
            )
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", c3d):
            raise DatasetError(
                f"{path}: row {i} ({printable(tag)}): c3d_file {printable(repr(c3d))} is not a plain file name"
            )
        out.append(ReleaseClip(i, c3d, tag, fs, fe, s, e, None if beats is None else int(beats)))
    return out


def read_release(src: Path | Source) -> Release:
    """Parse and check the release's metadata; nothing is written."""
    source = src if isinstance(src, Source) else Source(Path(src))
    src = source.root
    if not src.is_dir():
        raise DatasetError(f"{src}: no such directory")
    missing: list[str] = []
    dances: list[ReleaseDance] = []
    for t in DANCE_TYPES:
        rel = f"choreography/{t}.json"
        data = source.read(rel, MAX_JSON_BYTES, "JSON file")
        if data is not None:
            dances.extend(read_dances(src / rel, t, data))
        else:
            missing.append(rel)
    extra = (
        sorted(p.name for p in (src / "choreography").glob("*.json") if p.stem not in DANCE_TYPES)
        if (src / "choreography").is_dir()
        else []
    )
    if extra:
        raise DatasetError(
            f"{src / 'choreography'}: files {printable(str(extra))} name unknown dance types; known: "
            f"{list(DANCE_TYPES)}"
        )
    if not dances:
        raise DatasetError(f"{src}: no choreography/<type>.json files; is this the ChoreoNet release?")
    data = source.read("movement_interval.csv", MAX_CSV_BYTES, "CSV file")
    clips = read_intervals(src / "movement_interval.csv", data) if data is not None else []
    if data is None:
        missing.append("movement_interval.csv")
    names = [d.name for d in dances]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise DatasetError(
            f"{src / 'choreography'}: dance names {printable(str(dup))} occur more than once; names are the dances' "
            "keys"
        )
    return Release(dances, clips, missing)


# -- import ------------------------------------------------------------------------


@dataclass
class ImportSummary:
    dataset: Path
    dances_added: int = 0
    dances_revised: int = 0
    dances_unchanged: int = 0
    files_copied: int = 0
    files_known: int = 0
    missing: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # what the readers noticed, also in the manifest's import_report

    def as_text(self) -> str:
        lines = [
            f"imported into {self.dataset}: {self.dances_added} dances added, {self.dances_revised} revised, "
            f"{self.dances_unchanged} unchanged",
            f"files: {self.files_copied} copied/probed, {self.files_known} already known",
        ]
        if self.missing:
            lines.append(
                f"absent in the source ({len(self.missing)}), recorded and skipped: " + ", ".join(self.missing)
            )
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


def _cau_record(name: str, beats: int | None) -> Cau:
    if name in SPECIAL_TOKENS:
        return Cau(
            cau=name, dance_type=None, kind="special", n_beats=1 if name == "NIL" else None, figure=None, variant=None
        )
    if name in NO_MOTION_TOKENS:
        return Cau(cau=name, dance_type=None, kind="no_motion", n_beats=None, figure=None, variant=None)
    m = CAU_NAME.match(name)
    if m:
        return Cau(
            cau=name,
            dance_type=m.group(1),
            kind="motion",
            n_beats=beats,
            figure=int(m.group(2)),
            variant=int(m.group(3)),
        )
    return Cau(cau=name, dance_type=None, kind="motion", n_beats=beats, figure=None, variant=None)


def _merge(old: pd.DataFrame, new: pd.DataFrame, key: str) -> pd.DataFrame:
    """Rows of ``new`` replace rows of ``old`` with the same key; other old rows stay."""
    kept = old[~old[key].isin(new[key])]
    return pd.concat([kept, new], ignore_index=True) if len(kept) else new


IMPORT_MARKER = ".import-in-progress"  # a first import that has not committed yet; a re-run resumes it
FIRST_IMPORT_LOCK_TIMEOUT_S = 2.0


@dataclass
class _Probed:
    """What phase 1 learnt about a source file, before anything is stored."""

    rel: str  # in the release
    path: Path
    sha256: str
    facts: Any = None  # AudioInfo, MarkerData facts (C3dFile, marker rows, notes), or the known row


def import_release(
    src: Path, dst: Path, show_progress: bool = False, decode_audio: bool = True, follow_links: bool = False
) -> ImportSummary:
    """Import the release at ``src`` into the dataset ``dst`` (created if absent).

    Three phases: read and check the metadata and probe every file (nothing is
    written), store the files, commit the tables. A first import holds the dataset
    lock from creating the directory to its commit, so no other writer can commit
    into a dataset that a failed import then removes; a killed first import leaves
    a marker, and a re-run finishes the job.
    """
    source = Source(Path(src), follow_links)
    dst = Path(dst)
    release = read_release(source)  # fails before anything is written
    with tqdm(desc="import files", unit="file", disable=not show_progress, leave=False) as bar:
        if (dst / MANIFEST_NAME).exists():
            return _import_into(Dataset.open(dst), source, release, bar, decode_audio)
        return _first_import(dst, source, release, bar, decode_audio)


def _first_import(dst: Path, source: Source, release: Release, bar: tqdm, decode_audio: bool) -> ImportSummary:
    made_dir = not os.path.lexists(dst)
    if not made_dir:
        if not dst.is_dir() or dst.is_symlink():
            raise DatasetError(f"{dst}: exists and is not a directory; choose an empty or new directory")
        entries = set(os.listdir(dst))
        if entries and IMPORT_MARKER not in entries:
            raise DatasetError(f"{dst}: exists, is not empty and holds no dataset; choose an empty or new directory")
    summary = ImportSummary(dst, missing=list(release.missing))
    probed = _probe(None, source, release, bar, decode_audio, summary)  # still nothing written
    dst.mkdir(parents=True, exist_ok=True)
    marker = dst / IMPORT_MARKER
    if not marker.exists():
        atomic_write_bytes(marker, (json.dumps({"source": str(source.root), "started_at": utc_now()}) + "\n").encode())
    ds = Dataset(dst)
    try:
        with ds.lock(FIRST_IMPORT_LOCK_TIMEOUT_S):
            if ds.manifest_path.exists():
                raise ConflictError(
                    f"{dst}: another writer created a dataset here while this import started; nothing was imported, "
                    "run it again"
                )
            ds.clean_leftovers()
            Dataset.create(dst, message=f"import {source.root}")
            _store_and_commit(ds, source, release, probed, summary)
            marker.unlink()
    except ConflictError:
        raise  # the directory is another writer's: touch nothing
    except BaseException:
        # The lock was held from before the dataset existed: everything in it is this
        # import's (or a killed earlier attempt's, by the marker). Remove it all.
        for p in list(dst.iterdir()) if dst.is_dir() else []:
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
        if made_dir:
            with contextlib.suppress(OSError):
                dst.rmdir()
        raise
    return summary


def _import_into(ds: Dataset, source: Source, release: Release, bar: tqdm, decode_audio: bool) -> ImportSummary:
    summary = ImportSummary(ds.root, missing=list(release.missing))
    probed = _probe(ds, source, release, bar, decode_audio, summary)
    _store_and_commit(ds, source, release, probed, summary)
    with contextlib.suppress(FileNotFoundError):
        (ds.root / IMPORT_MARKER).unlink()  # a first import killed after its first commit: now finished
    return summary


def _probe(
    ds: Dataset | None, source: Source, release: Release, bar: tqdm, decode_audio: bool, summary: ImportSummary
) -> dict[str, Any]:
    """Phase 1: every source file the release names, checked, hashed and probed; nothing is written."""
    from choreo.dataset.mocap.ingest import marker_rows
    from choreo.dataset.mocap.io import MocapError, read_c3d

    wanted = sorted({(d.dance_type, d.dance_id) for d in release.dances}, key=lambda k: (k[0], k[1]))
    stems = {c.c3d_file for c in release.clips}
    if (source.root / "raw_c3d").is_dir():
        stems |= {p.stem for p in (source.root / "raw_c3d").glob("*.c3d")}
    bar.reset(total=len(wanted) + len(stems))
    known = ds.read_tables(["tracks", "c3d_files", "c3d_markers"]) if ds is not None else None
    known_audio = {r.sha256: r for r in known["tracks"].itertuples() if isinstance(r.sha256, str)} if known else {}
    known_c3d = {r.sha256: r for r in known["c3d_files"].itertuples() if isinstance(r.sha256, str)} if known else {}
    with_markers = set(known["c3d_markers"]["c3d_id"]) if known else set()

    audio: dict[tuple[str, int], _Probed | None] = {}
    for t, did in wanted:
        rel = f"music/{t}/{did}.mp3"
        bar.set_postfix_str(rel)
        bar.update()
        p = source.file(rel)
        if p is None:
            audio[(t, did)] = None
            continue
        digest = sha256_file(p)
        prev = known_audio.get(digest)
        if prev is not None and not pd.isna(prev.duration_s):
            audio[(t, did)] = _Probed(rel, p, digest, prev)
            continue
        try:
            info = probe_audio(p, decode=decode_audio)
        except MediaError as exc:
            raise DatasetError(printable(str(exc))) from None
        audio[(t, did)] = _Probed(rel, p, digest, info)

    c3d: dict[str, _Probed | None] = {}
    for stem in sorted(stems):
        rel = f"raw_c3d/{stem}.c3d"
        bar.set_postfix_str(rel)
        bar.update()
        p = source.file(rel)
        if p is None:
            c3d[stem] = None
            continue
        digest = sha256_file(p)
        prev = known_c3d.get(digest)
        if prev is not None and prev.c3d_id == stem and stem in with_markers:
            c3d[stem] = _Probed(rel, p, digest, prev)
            continue
        try:
            d = read_c3d(p)  # the toolkit's one C3D reader, as 'choreo mocap add' uses
        except MocapError as exc:
            raise DatasetError(printable(str(exc))) from None
        row = C3dFile(
            c3d_id=stem,
            sha256=digest,
            path=None,
            frame_rate_hz=d.frame_rate_hz,
            n_frames=d.n_frames,
            first_frame=d.first_frame,
            n_markers=d.n_markers,
            units=d.units.lower(),
        )
        c3d[stem] = _Probed(rel, p, digest, {"row": row, "markers": marker_rows(stem, d), "notes": d.notes})
    return {"audio": audio, "c3d": c3d, "wanted": wanted}


def _store_and_commit(
    ds: Dataset, source: Source, release: Release, probed: dict[str, Any], summary: ImportSummary
) -> None:
    """Phases 2 and 3: store the probed files, then commit every table at once.

    On failure the files this call stored are removed again (those no table
    references), so an import that exits 2 leaves nothing behind.
    """
    created: list[Path] = []
    try:
        _store_and_commit_inner(ds, source, release, probed, summary, created)
    except BaseException:
        if created:
            with ds.lock():
                m = ds.manifest()
                t = ds.read_tables(["tracks", "c3d_files"], m)
                used = {str(x) for x in pd.concat([t["tracks"]["path"], t["c3d_files"]["path"]]).dropna()}
                for path in created:
                    if path.relative_to(ds.root.resolve()).as_posix() not in used:
                        with contextlib.suppress(FileNotFoundError):
                            path.unlink()
        raise


def _stored(ds: Dataset, pr: _Probed, folder: str, suffix: str, created: list[Path]) -> str:
    rel, digest = ds.store_file(pr.path, folder, suffix, created)
    if digest != pr.sha256:
        raise DatasetError(
            f"{pr.path}: changed while it was imported (SHA-256 {digest[:12]}... now, {pr.sha256[:12]}... when "
            "probed); run the import again"
        )
    return rel


def _store_and_commit_inner(
    ds: Dataset, source: Source, release: Release, probed: dict[str, Any], summary: ImportSummary, created: list[Path]
) -> None:
    tracks: list[Track] = []
    for t, did in probed["wanted"]:
        rel = f"music/{t}/{did}.mp3"
        tid = f"{t}-{did}"
        title = f"{DANCE_TYPES[t]} {did}"
        pr = probed["audio"][(t, did)]
        if pr is None:
            summary.missing.append(rel)
            tracks.append(
                Track(
                    track_id=tid,
                    dance_type=t,
                    title=title,
                    path=rel,
                    sha256=None,
                    duration_s=None,
                    header_duration_s=None,
                    sample_rate_hz=None,
                    n_channels=None,
                    release_dance_id=did,
                )
            )
            continue
        stored = _stored(ds, pr, "audio", pr.path.suffix, created)
        if not isinstance(pr.facts, AudioInfo):  # a known row: reuse what was measured
            prev = pr.facts
            summary.files_known += 1
            tracks.append(
                Track(
                    track_id=tid,
                    dance_type=t,
                    title=title,
                    path=stored,
                    sha256=pr.sha256,
                    duration_s=float(prev.duration_s),
                    header_duration_s=float(prev.header_duration_s),
                    sample_rate_hz=int(prev.sample_rate_hz),
                    n_channels=int(prev.n_channels),
                    release_dance_id=did,
                )
            )
            continue
        info = pr.facts
        summary.files_copied += 1
        tracks.append(
            Track(
                track_id=tid,
                dance_type=t,
                title=title,
                path=stored,
                sha256=pr.sha256,
                duration_s=info.duration_s,
                header_duration_s=info.header_duration_s,
                sample_rate_hz=info.sample_rate_hz,
                n_channels=info.n_channels,
                release_dance_id=did,
            )
        )

    c3d_rows: list[C3dFile] = []
    marker_rows: list = []
    fresh_markers: set[str] = set()
    notes: list[str] = []
    rates: dict[str, float] = {}
    for stem, pr in sorted(probed["c3d"].items()):
        if pr is None:
            summary.missing.append(f"raw_c3d/{stem}.c3d")
            c3d_rows.append(
                C3dFile(
                    c3d_id=stem,
                    sha256=None,
                    path=None,
                    frame_rate_hz=None,
                    n_frames=None,
                    first_frame=None,
                    n_markers=None,
                    units=None,
                )
            )
            continue
        stored = _stored(ds, pr, "c3d", ".c3d", created)
        if isinstance(pr.facts, dict):  # read now (a known file carries its stored row)
            row, markers, file_notes = pr.facts["row"], pr.facts["markers"], pr.facts["notes"]
            summary.files_copied += 1
            c3d_rows.append(
                C3dFile(
                    c3d_id=stem,
                    sha256=pr.sha256,
                    path=stored,
                    frame_rate_hz=row.frame_rate_hz,
                    n_frames=row.n_frames,
                    first_frame=row.first_frame,
                    n_markers=row.n_markers,
                    units=row.units,
                )
            )
            marker_rows += markers
            fresh_markers.add(stem)
            notes += list(file_notes)
        else:
            prev = pr.facts
            summary.files_known += 1
            c3d_rows.append(
                C3dFile(
                    c3d_id=stem,
                    sha256=pr.sha256,
                    path=stored,
                    frame_rate_hz=prev.frame_rate_hz,
                    n_frames=prev.n_frames,
                    first_frame=prev.first_frame,
                    n_markers=prev.n_markers,
                    units=prev.units,
                )
            )
        rates[stem] = float(c3d_rows[-1].frame_rate_hz)

    # Clips, keyed '<CAU>@<c3d>' ('#2', '#3' for repeats in one file).
    clips: list[Clip] = []
    seen: dict[str, int] = {}
    for c in release.clips:
        base = f"{c.movement_tag}@{c.c3d_file}"
        seen[base] = seen.get(base, 0) + 1
        cid = base if seen[base] == 1 else f"{base}#{seen[base]}"
        clips.append(
            Clip(
                clip_id=cid,
                cau=c.movement_tag,
                c3d_id=c.c3d_file,
                start_frame=c.start_frame,
                end_frame=c.end_frame,
                frame_rate_hz=rates.get(c.c3d_file, RELEASE_MOCAP_FPS),
                n_beats=c.beats,
                release_row=c.row,
                release_half_start_frame=c.fake_start_frame,
                release_half_end_frame=c.fake_end_frame,
            )
        )

    # CAU library: every name the clips or dances use; beats from the first clip that states them.
    clip_beats: dict[str, int] = {}
    for c in release.clips:
        if c.beats is not None:
            clip_beats.setdefault(c.movement_tag, c.beats)
    names = list(
        dict.fromkeys(
            [c.movement_tag for c in release.clips]
            + [m for d in release.dances for m in d.movements]
            + list(SPECIAL_TOKENS)
        )
    )
    caus = [_cau_record(n, clip_beats.get(n)) for n in names]
    # CAUs without a clip take the beats their dances give them, when those agree.
    dance_beats: dict[str, set[int]] = {}
    for d in release.dances:
        for m, b in zip(d.movements, d.durations):
            dance_beats.setdefault(m, set()).add(b)
    caus = [
        c
        if c.n_beats is not None or c.kind != "motion" or len(dance_beats.get(c.cau, ())) != 1
        else Cau(
            cau=c.cau,
            dance_type=c.dance_type,
            kind=c.kind,
            n_beats=next(iter(dance_beats[c.cau])),
            figure=c.figure,
            variant=c.variant,
        )
        for c in caus
    ]

    with ds.transaction(f"import-choreonet {source.root}") as txn:
        txn.write("tracks", _merge(txn.read("tracks"), frame_from_records("tracks", tracks), "track_id"))
        txn.write("c3d_files", _merge(txn.read("c3d_files"), frame_from_records("c3d_files", c3d_rows), "c3d_id"))
        if fresh_markers:  # per-marker gaps, as 'choreo mocap add' records them
            mk = txn.read("c3d_markers")
            txn.write(
                "c3d_markers",
                pd.concat(
                    [mk[~mk["c3d_id"].isin(fresh_markers)], frame_from_records("c3d_markers", marker_rows)],
                    ignore_index=True,
                ),
            )
        txn.write("clips", _merge(txn.read("clips"), frame_from_records("clips", clips), "clip_id"))
        txn.write("caus", _merge(txn.read("caus"), frame_from_records("caus", caus), "cau"))

        ch, st = txn.read("choreographies"), txn.read("steps")
        cur = latest(ch).set_index("choreography_id") if len(ch) else None
        new_ch: list[Choreography] = []
        new_st = []
        now = utc_now()
        for d in release.dances:
            specs = [StepSpec(m, b) for m, b in zip(d.movements, d.durations)]
            start_s, end_s = music_frame_to_s(d.start_pos), music_frame_to_s(d.end_pos)
            rev = 1
            if cur is not None and d.name in cur.index:
                row = cur.loc[d.name]
                rev = int(row["revision"])
                old = st[(st["choreography_id"] == d.name) & (st["revision"] == rev)].sort_values("position")
                same = (
                    list(old["cau"]) == d.movements
                    and list(old["n_beats"]) == d.durations
                    and s_to_music_frame(float(row["start_s"])) == d.start_pos
                    and not pd.isna(row["end_s"])
                    and s_to_music_frame(float(row["end_s"])) == d.end_pos
                )
                if same:
                    summary.dances_unchanged += 1
                    continue
                rev += 1
                summary.dances_revised += 1
            else:
                summary.dances_added += 1
            new_ch.append(
                Choreography(
                    choreography_id=d.name,
                    revision=rev,
                    name=d.name,
                    track_id=f"{d.dance_type}-{d.dance_id}",
                    dance_type=d.dance_type,
                    annotator=RELEASE_ANNOTATOR,
                    status="approved",
                    start_s=start_s,
                    end_s=end_s,
                    grid_offset_beat=None,
                    created_at=now,
                    comment="imported from the ChoreoNet release" if rev == 1 else "re-imported: the release changed",
                    release_order=d.order,
                )
            )
            new_st.extend(make_steps(d.name, rev, specs))
        if new_ch:
            txn.write(
                "choreographies", pd.concat([ch, frame_from_records("choreographies", new_ch)], ignore_index=True)
            )
            txn.write("steps", pd.concat([st, frame_from_records("steps", new_st)], ignore_index=True))
        txn.import_report = {
            "source": str(source.root),
            "imported_at": now,
            "missing_files": sorted(summary.missing),
            "notes": notes,
        }
    summary.notes = notes


# -- export ------------------------------------------------------------------------


def _fmt(x: float | None) -> str:
    """A number as the release writes it: integers without '.0', others at shortest round-trip."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return ""
    x = float(x)
    return str(int(x)) if x.is_integer() else repr(x)


def export_release(ds: Dataset, out: Path, copy_media: bool = True) -> dict[str, int]:
    """Write the dataset in the release layout to ``out`` (which must not exist or be empty)."""
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise DatasetError(f"{out}: exists and is not an empty directory; export writes a new directory")
    t = ds.read_tables()
    tracks = t["tracks"].set_index("track_id")
    cur = latest(t["choreographies"])
    steps = t["steps"]
    by_type: dict[str, list[dict[str, Any]]] = {}
    next_id: dict[str, int] = {}
    for dt in DANCE_TYPES:
        ids = tracks[tracks["dance_type"] == dt]["release_dance_id"].dropna()
        next_id[dt] = int(ids.max()) + 1 if len(ids) else 1
    used: set[tuple[str, int]] = set()
    extra_music: list[
        tuple[str, int, str]
    ] = []  # (dance type, dance_id, track_id): ids beside a track's own release id
    order = cur.assign(_o=cur["release_order"].fillna(10**9)).sort_values(["dance_type", "_o", "name"], kind="stable")
    grouped = {k: g for k, g in steps.groupby(["choreography_id", "revision"], sort=False)}
    for r in order.itertuples():
        if r.dance_type not in DANCE_TYPES:
            raise DatasetError(
                f"{ds.root}: choreography {printable(repr(r.name))} has dance type {printable(repr(r.dance_type))}, "
                f"not one of {list(DANCE_TYPES)}; nothing was written"
            )
        tr = tracks.loc[r.track_id] if r.track_id in tracks.index else None
        # Each dance has its own dance_id (the release names music files by it): the first dance of a release
        # track keeps the track's id, any other dance gets a new one and its own copy of the music.
        if (
            tr is not None
            and not pd.isna(tr["release_dance_id"])
            and (r.dance_type, int(tr["release_dance_id"])) not in used
        ):
            did = int(tr["release_dance_id"])
        else:
            did = next_id[r.dance_type]
            next_id[r.dance_type] += 1
            extra_music.append((r.dance_type, did, r.track_id))
        used.add((r.dance_type, did))
        g = grouped.get((r.choreography_id, r.revision))
        g = g.sort_values("position") if g is not None else steps.iloc[0:0]
        end_s = r.end_s if not pd.isna(r.end_s) else None
        if end_s is None:
            raise DatasetError(f"{ds.root}: choreography '{r.name}' has no end time; the release format needs end_pos")
        by_type.setdefault(r.dance_type, []).append(
            {
                "name": r.name,
                "dance_type": r.dance_type,
                "dance_id": did,
                "start_pos": s_to_music_frame(float(r.start_s)),
                "end_pos": s_to_music_frame(float(end_s)),
                "movements": [str(c) for c in g["cau"]],
                "durations": [int(b) for b in g["n_beats"]],
            }
        )

    clips = t["clips"].assign(_o=t["clips"]["release_row"].fillna(10**9)).sort_values(["_o", "clip_id"], kind="stable")
    lines = [",".join(CSV_COLUMNS)]
    for c in clips.itertuples():
        check_file_name(
            str(c.c3d_id), f"clip {printable(repr(c.clip_id))}: c3d_id"
        )  # the CSV names the file raw_c3d/<c3d_id>.c3d
        if re.search(r'[,"\r\n]', str(c.cau)):
            raise DatasetError(
                f"{ds.root}: clip {printable(repr(c.clip_id))}: CAU {printable(repr(c.cau))} cannot be written as a "
                "CSV cell; nothing was written"
            )
        hs = c.release_half_start_frame if not pd.isna(c.release_half_start_frame) else c.start_frame / 2 + 1
        he = c.release_half_end_frame if not pd.isna(c.release_half_end_frame) else c.end_frame / 2
        lines.append(
            ",".join(
                [
                    c.c3d_id,
                    c.cau,
                    _fmt(hs),
                    _fmt(he),
                    _fmt(c.start_frame),
                    _fmt(c.end_frame),
                    "" if pd.isna(c.n_beats) else str(int(c.n_beats)),
                ]
            )
        )

    # Every name that comes from the tables is checked before anything is written:
    # a key like '../../x' must not place a file outside the export.
    files: list[tuple[tuple[str, ...], bytes | Path]] = []
    for dt, dances in by_type.items():
        if dt not in DANCE_TYPES:
            raise DatasetError(
                f"{ds.root}: choreography {printable(repr(dances[0]['name']))} has dance type {printable(repr(dt))}, "
                f"not one of {list(DANCE_TYPES)}; nothing was written"
            )
        files.append((("choreography", f"{dt}.json"), json.dumps(dances).encode()))
    files.append((("movement_interval.csv",), "\r\n".join(lines).encode()))
    if copy_media:
        for tid, tr in tracks.iterrows():
            if isinstance(tr["sha256"], str) and not pd.isna(tr["release_dance_id"]):
                srcp = ds.resolve(tr["path"])
                if srcp.exists():
                    dt = str(tr["dance_type"])
                    if dt not in DANCE_TYPES:
                        raise DatasetError(
                            f"{ds.root}: track {printable(repr(tid))} has dance type {printable(repr(dt))}, not one "
                            f"of {list(DANCE_TYPES)}; nothing was written"
                        )
                    files.append((("music", dt, f"{int(tr['release_dance_id'])}{srcp.suffix}"), srcp))
        for dt, did, tid in extra_music:
            tr = tracks.loc[tid] if tid in tracks.index else None
            if tr is not None and isinstance(tr["sha256"], str) and ds.resolve(tr["path"]).exists():
                srcp = ds.resolve(tr["path"])
                files.append((("music", dt, f"{did}{srcp.suffix}"), srcp))
        for f in t["c3d_files"].itertuples():
            if isinstance(f.path, str):
                srcp = ds.resolve(f.path)
                if srcp.exists():
                    files.append((("raw_c3d", f"{f.c3d_id}.c3d"), srcp))
    for parts, _ in files:
        for part in parts:
            check_file_name(part, "export file name")
    names = [parts for parts, _ in files]
    dup = sorted({"/".join(n) for n in names if names.count(n) > 1})
    if dup:
        raise DatasetError(f"{ds.root}: two records would be exported to the same file {dup}; nothing was written")

    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    try:
        share_like_open(tmp, directory=True)
        n_media = 0
        for parts, content in files:
            dstp = inside(tmp, *parts, what="export file name")
            if isinstance(content, bytes):
                atomic_write_bytes(dstp, content)
                continue
            dstp.parent.mkdir(parents=True, exist_ok=True)
            with open_regular(content, what="stored media file") as fh, open(dstp, "xb") as dst_fh:
                shutil.copyfileobj(fh, dst_fh, 1 << 20)
            n_media += 1
        if out.exists():
            out.rmdir()
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"dances": sum(len(v) for v in by_type.values()), "clips": len(clips), "media_files": n_media}
