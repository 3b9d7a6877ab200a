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
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from datetime import datetime
from pathlib import Path
from typing import Any, Literal, overload

import pandas as pd
from tqdm import tqdm

from choreo import schemas
from choreo.dataset.choreography import StepSpec, latest, make_steps
from choreo.dataset.media import MediaError, probe_audio
from choreo.dataset.records import (
    DANCE_TYPES,
    NO_MOTION_TOKENS,
    SPECIAL_TOKENS,
    C3dFile,
    C3dMarker,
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
    Transaction,
    atomic_write_bytes,
    check_file_name,
    file_kind,
    inside,
    iso_utc,
    open_regular,
    printable,
    read_regular,
    sha256_file,
    share_like_open,
    utc_now,
    utc_time,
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
    validator = schemas.validator("choreonet_dance")
    out = []
    for i, rec in enumerate(raw):
        label = f"record {i}" + (
            f" ({printable(rec['name'])[:80]})" if isinstance(rec, dict) and isinstance(rec.get("name"), str) else ""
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


@overload
def _number(path: Path, row: int, column: str, text: str, allow_empty: Literal[False] = False) -> float: ...
@overload
def _number(path: Path, row: int, column: str, text: str, allow_empty: bool) -> float | None: ...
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
    path: Path | None  # None: absent from the source
    row: Track | C3dFile  # its table row; the stored path is filled in when the file is stored
    known: bool = False  # the dataset has measured this file already (by its SHA-256): nothing was decoded or read
    markers: list[C3dMarker] = field(default_factory=list)  # a C3D file read now: its markers and their gaps
    notes: list[str] = field(default_factory=list)  # a file read now: what its reader or decoder noticed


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

    audio: dict[tuple[str, int], _Probed] = {}
    for t, did in wanted:
        rel = f"music/{t}/{did}.mp3"
        bar.set_postfix_str(rel)
        bar.update()
        p = source.file(rel)
        if p is None:
            audio[(t, did)] = _Probed(rel, None, _track_row(t, did, rel, None, None))
            continue
        digest = sha256_file(p)
        prev = known_audio.get(digest)
        if prev is not None and not pd.isna(prev.duration_s):
            audio[(t, did)] = _Probed(rel, p, _track_row(t, did, rel, digest, prev), known=True)
            continue
        try:
            info = probe_audio(p, decode=decode_audio)
        except MediaError as exc:
            raise DatasetError(printable(str(exc))) from None
        audio[(t, did)] = _Probed(rel, p, _track_row(t, did, rel, digest, info), notes=list(info.notes))

    c3d: dict[str, _Probed] = {}
    for stem in sorted(stems):
        rel = f"raw_c3d/{stem}.c3d"
        bar.set_postfix_str(rel)
        bar.update()
        p = source.file(rel)
        if p is None:
            c3d[stem] = _Probed(rel, None, _c3d_row(stem, None, None))
            continue
        digest = sha256_file(p)
        prev = known_c3d.get(digest)
        if prev is not None and prev.c3d_id == stem and stem in with_markers:
            c3d[stem] = _Probed(rel, p, _c3d_row(stem, digest, prev), known=True)
            continue
        try:
            d = read_c3d(p)  # the toolkit's one C3D reader, as 'choreo mocap add' uses
        except MocapError as exc:
            raise DatasetError(printable(str(exc))) from None
        row = _c3d_row(stem, digest, replace(d, units=d.units.lower()))  # units stored in lower case, as mocap add
        c3d[stem] = _Probed(rel, p, row, markers=marker_rows(stem, d), notes=list(d.notes))
    return {"audio": audio, "c3d": c3d}


def _track_row(dance_type: str, dance_id: int, rel: str, sha256: str | None, measured: Any) -> Track:
    """The tracks row of a release dance's music, at its path in the release until the file is stored.

    ``measured`` is the probe's :class:`~choreo.dataset.media.AudioInfo`, the dataset's row for the same
    file, or None when the file is absent from the source (the row then keeps the release path and null
    measurements).
    """
    return Track(
        track_id=f"{dance_type}-{dance_id}",
        dance_type=dance_type,
        title=f"{DANCE_TYPES[dance_type]} {dance_id}",
        path=rel,
        sha256=sha256,
        duration_s=None if measured is None else float(measured.duration_s),
        header_duration_s=None if measured is None else float(measured.header_duration_s),
        sample_rate_hz=None if measured is None else int(measured.sample_rate_hz),
        n_channels=None if measured is None else int(measured.n_channels),
        release_dance_id=dance_id,
    )


def _c3d_row(stem: str, sha256: str | None, read: Any) -> C3dFile:
    """The c3d_files row of a release C3D file, without its stored path yet.

    ``read`` is what the C3D reader returned, the dataset's row for the same file, or None when the
    file is absent from the source (null facts).
    """
    return C3dFile(
        c3d_id=stem,
        sha256=sha256,
        path=None,
        frame_rate_hz=None if read is None else read.frame_rate_hz,
        n_frames=None if read is None else read.n_frames,
        first_frame=None if read is None else read.first_frame,
        n_markers=None if read is None else read.n_markers,
        units=None if read is None else read.units,
    )


def _store_and_commit(
    ds: Dataset, source: Source, release: Release, probed: dict[str, Any], summary: ImportSummary
) -> None:
    """Phases 2 and 3: store the probed files, then commit every table at once.

    On failure the files this call stored are removed again (those no table
    references), so an import that exits 2 leaves nothing behind.
    """
    created: list[Path] = []
    try:
        tracks = _store_files(ds, probed["audio"].values(), "audio", summary, created)
        c3d_files = _store_files(ds, probed["c3d"].values(), "c3d", summary, created)
        _commit(ds, source, release, tracks, c3d_files, probed, summary)
    except BaseException:
        if created:
            _remove_unreferenced(ds, created)
        raise


def _remove_unreferenced(ds: Dataset, created: list[Path]) -> None:
    """Remove the stored files of ``created`` that no committed table references."""
    with ds.lock():
        t = ds.read_tables(["tracks", "c3d_files"], ds.manifest())
        used = {str(x) for x in pd.concat([t["tracks"]["path"], t["c3d_files"]["path"]]).dropna()}
        for path in created:
            if path.relative_to(ds.root.resolve()).as_posix() not in used:
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()


def _store_files(
    ds: Dataset, probed: Iterable[_Probed], folder: str, summary: ImportSummary, created: list[Path]
) -> list[Any]:
    """Phase 2: copy each file the source holds into ``folder``; the probed rows, with their stored paths.

    A file absent from the source keeps its row as probed and is counted as missing.
    """
    rows = []
    for pr in probed:
        if pr.path is None:
            summary.missing.append(pr.rel)
            rows.append(pr.row)
            continue
        rows.append(replace(pr.row, path=_stored(ds, pr.path, pr.row.sha256, folder, created)))
        if pr.known:
            summary.files_known += 1
        else:
            summary.files_copied += 1
    return rows


def _stored(ds: Dataset, path: Path, probed_sha256: str | None, folder: str, created: list[Path]) -> str:
    """Store ``path`` in the dataset's ``folder``; refused if it is no longer the file that was probed."""
    rel, digest = ds.store_file(path, folder, path.suffix, created)
    if digest != probed_sha256:
        raise DatasetError(
            f"{path}: changed while it was imported (SHA-256 {digest[:12]}... now, {str(probed_sha256)[:12]}... when "
            "probed); run the import again"
        )
    return rel


def _commit(
    ds: Dataset,
    source: Source,
    release: Release,
    tracks: list[Track],
    c3d_files: list[C3dFile],
    probed: dict[str, Any],
    summary: ImportSummary,
) -> None:
    """Phase 3: every table the import touches, and the import report, in one transaction."""
    rates = {f.c3d_id: float(f.frame_rate_hz) for f in c3d_files if f.frame_rate_hz is not None}
    clips = _clip_rows(release.clips, rates)
    caus = _cau_rows(release)
    read_now = [pr for pr in probed["c3d"].values() if pr.path is not None and not pr.known]
    notes = [n for pr in [*probed["audio"].values(), *read_now] for n in pr.notes]
    with ds.transaction(f"import-choreonet {source.root}") as txn:
        txn.write("tracks", _merge(txn.read("tracks"), frame_from_records("tracks", tracks), "track_id"))
        txn.write("c3d_files", _merge(txn.read("c3d_files"), frame_from_records("c3d_files", c3d_files), "c3d_id"))
        if read_now:  # per-marker gaps, as 'choreo mocap add' records them
            markers = [m for pr in read_now for m in pr.markers]
            _replace_rows(txn, "c3d_markers", "c3d_id", {pr.row.c3d_id for pr in read_now}, markers)
        txn.write("clips", _merge(txn.read("clips"), frame_from_records("clips", clips), "clip_id"))
        txn.write("caus", _merge(txn.read("caus"), frame_from_records("caus", caus), "cau"))
        now = utc_time()
        _add_revisions(txn, release.dances, now, summary)
        txn.import_report = {
            "source": str(source.root),
            "imported_at": iso_utc(now),
            "missing_files": sorted(summary.missing),
            "notes": notes,
        }
    summary.notes = notes


def _replace_rows(txn: Transaction, table: str, key: str, keys: set[str], rows: list[Any]) -> None:
    """Stage ``table`` with the rows whose ``key`` is in ``keys`` replaced by ``rows``."""
    old = txn.read(table)
    txn.write(table, pd.concat([old[~old[key].isin(keys)], frame_from_records(table, rows)], ignore_index=True))


def _clip_rows(clips: list[ReleaseClip], rates_hz: dict[str, float]) -> list[Clip]:
    """One clip per CSV row, keyed '<CAU>@<c3d>' ('#2', '#3' for repeats in one file).

    A clip's frame rate is its C3D file's; the release's mocap rate where the file is absent.
    """
    out: list[Clip] = []
    seen: dict[str, int] = {}
    for c in clips:
        base = f"{c.movement_tag}@{c.c3d_file}"
        seen[base] = seen.get(base, 0) + 1
        out.append(
            Clip(
                clip_id=base if seen[base] == 1 else f"{base}#{seen[base]}",
                cau=c.movement_tag,
                c3d_id=c.c3d_file,
                start_frame=c.start_frame,
                end_frame=c.end_frame,
                frame_rate_hz=rates_hz.get(c.c3d_file, RELEASE_MOCAP_FPS),
                n_beats=c.beats,
                release_row=c.row,
                release_half_start_frame=c.fake_start_frame,
                release_half_end_frame=c.fake_end_frame,
            )
        )
    return out


def _cau_rows(release: Release) -> list[Cau]:
    """The CAU library: every name the clips or dances use, and the special tokens.

    A CAU's beats are those of the first clip that states them; a CAU without them takes the
    beats its dances give it, when those all agree.
    """
    clip_beats: dict[str, int] = {}
    for c in release.clips:
        if c.beats is not None:
            clip_beats.setdefault(c.movement_tag, c.beats)
    dance_beats: dict[str, set[int]] = {}
    for d in release.dances:
        for m, b in zip(d.movements, d.durations):
            dance_beats.setdefault(m, set()).add(b)

    def beats(name: str) -> int | None:
        if name in clip_beats:
            return clip_beats[name]
        agreed = dance_beats.get(name, set())
        return next(iter(agreed)) if len(agreed) == 1 else None

    used = [c.movement_tag for c in release.clips] + [m for d in release.dances for m in d.movements]
    return [_cau_record(n, beats(n)) for n in dict.fromkeys(used + list(SPECIAL_TOKENS))]


def _add_revisions(txn: Transaction, dances: list[ReleaseDance], now: datetime, summary: ImportSummary) -> None:
    """Stage a revision of each dance that is new in the release or changed there; count them in ``summary``."""
    ch, st = txn.read("choreographies"), txn.read("steps")
    current = latest(ch).set_index("choreography_id") if len(ch) else None
    new_ch: list[Choreography] = []
    new_st: list[Any] = []
    for d in dances:
        rev = _next_revision(d, current, st)
        if rev is None:
            summary.dances_unchanged += 1
            continue
        if rev == 1:
            summary.dances_added += 1
        else:
            summary.dances_revised += 1
        new_ch.append(_choreography_row(d, rev, now))
        new_st.extend(make_steps(d.name, rev, [StepSpec(m, b) for m, b in zip(d.movements, d.durations)]))
    if new_ch:
        txn.write("choreographies", pd.concat([ch, frame_from_records("choreographies", new_ch)], ignore_index=True))
        txn.write("steps", pd.concat([st, frame_from_records("steps", new_st)], ignore_index=True))


def _next_revision(d: ReleaseDance, current: pd.DataFrame | None, steps: pd.DataFrame) -> int | None:
    """The revision the release's dance ``d`` becomes: 1 if new, the next one if it changed, None if unchanged.

    Unchanged means the same CAUs with the same beats and the same start and end (in the release's music frames).
    """
    if current is None or d.name not in current.index:
        return 1
    row = current.loc[d.name]
    rev = int(row["revision"])
    old = steps[(steps["choreography_id"] == d.name) & (steps["revision"] == rev)].sort_values("position")
    same = (
        list(old["cau"]) == d.movements
        and list(old["n_beats"]) == d.durations
        and s_to_music_frame(float(row["start_s"])) == d.start_pos
        and not pd.isna(row["end_s"])
        and s_to_music_frame(float(row["end_s"])) == d.end_pos
    )
    return None if same else rev + 1


def _choreography_row(d: ReleaseDance, revision: int, now: datetime) -> Choreography:
    """The choreographies row of revision ``revision`` of the release's dance ``d``, approved by the release."""
    return Choreography(
        choreography_id=d.name,
        revision=revision,
        name=d.name,
        track_id=f"{d.dance_type}-{d.dance_id}",
        dance_type=d.dance_type,
        annotator=RELEASE_ANNOTATOR,
        status="approved",
        start_s=music_frame_to_s(d.start_pos),
        end_s=music_frame_to_s(d.end_pos),
        grid_offset_beat=None,
        created_at=now,
        comment="imported from the ChoreoNet release" if revision == 1 else "re-imported: the release changed",
        release_order=d.order,
    )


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
