"""The dataset directory on disk: the only module that reads and writes its files.

Layout::

    DS/dataset.json                  manifest: format version, revision, tables
    DS/tables/<table>.<hash>.parquet one immutable file per table version
    DS/audio/<sha256>.<ext>          music, content-addressed
    DS/c3d/<sha256>.c3d              motion capture, content-addressed
    DS/.dataset.lock                 the writers' lock
    DS/accounts.json                 accounts, password and session hashes (mode 0600; choreo.dataset.accounts),
                                     absent in a dataset without accounts; never exported
    DS/working/<dance>/<person>.json one person's unsaved edits of a dance (outside the history; see
                                     choreo.dataset.annotation.WorkingCopy)

Writes are transactions. Under the lock, a writer reads the manifest, writes
each changed table to a temporary file, fsyncs it and renames it to its
content-addressed name, then replaces ``dataset.json`` the same way. The rename
of the manifest is the commit point: a process killed at any moment before it
leaves the previous manifest, which still points at complete files. Table files
no longer referenced are removed after the commit. A writer that started from
an older dataset revision than the one on disk gets :class:`ConflictError`
instead of overwriting the newer data.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import math
import os
import re
import stat
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterator

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from filelock import FileLock, Timeout

from choreo import schemas
from choreo.dataset.card import CARD_NAME, build_card
from choreo.dataset.findings import Finding
from choreo.dataset.records import DANCE_TYPES, TABLES, DanceType
from choreo.dataset.schema import (
    arrow_schema,
    check_table,
    coerce_frame,
    empty_frame,
    from_arrow,
    to_arrow,
    upgrade_arrow,
)

FORMAT_VERSION = 1
MANIFEST_NAME = "dataset.json"
TABLE_DIR = "tables"
LOCK_NAME = ".dataset.lock"
WORKING_DIR = "working"
MAX_WORKING_BYTES = 4 << 20  # one dance's steps as JSON: a few kB; anything larger is not a working copy
ACCOUNTS_NAME = "accounts.json"  # accounts and sessions (choreo.dataset.accounts): never a table, card entry or export
MAX_ACCOUNTS_BYTES = 16 << 20  # a team's accounts and open sessions: a few kB
LOCK_TIMEOUT_S = 30.0
MAX_MANIFEST_BYTES = 16 << 20  # a manifest lists a few dozen tables: anything larger is not one
MAX_TABLE_ROWS = 5_000_000  # per table: about 1000 times the release (a few thousand rows per table)
MAX_TABLE_BYTES = 4 << 30  # uncompressed size of one table as its Parquet metadata states it
STALE_TMP_S = 3600.0  # a temporary file of a writer whose process cannot be checked is stale after this


class DatasetError(Exception):
    """Input the toolkit cannot use (exit code 2). The message names the file and the problem."""

    exit_code = 2


class ConflictError(DatasetError):
    """Someone else committed first; nothing was written (exit code 3)."""

    exit_code = 3


class InvalidTableError(DatasetError):
    """A write was refused because a table breaks its schema; nothing was written."""

    def __init__(self, table: str, findings: list[Finding]):
        self.table = table
        self.findings = findings
        shown = "\n  ".join(f.as_text() for f in findings[:10])
        more = f"\n  ... and {len(findings) - 10} more" if len(findings) > 10 else ""
        super().__init__(f"refused to write table '{table}': it breaks schemas/{table}.schema.json\n  {shown}{more}")


def utc_now() -> str:
    """Now as ISO 8601 text in UTC, to the microsecond: for the manifest and other JSON."""
    return iso_utc(utc_time())


def utc_time() -> datetime:
    """Now in UTC, to the microsecond: the ``created_at`` of a record (a timestamp column)."""
    return datetime.now(timezone.utc)


def iso_utc(t: datetime) -> str:
    """A UTC time as the ISO 8601 text JSON holds: '2026-01-31T12:00:00.000000Z'."""
    return t.strftime("%Y-%m-%dT%H:%M:%S.%fZ")


_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def printable(text: str) -> str:
    """``text`` with control characters (ESC, NUL, ...) escaped, so data cannot drive a terminal."""
    return _CONTROL.sub(lambda m: f"\\x{ord(m.group()):02x}", text)


def file_kind(mode: int) -> str:
    """What a path that is not a regular file is (from its ``st_mode``), for the message that refuses it."""
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


@contextlib.contextmanager
def open_regular(path: Path, max_bytes: int | None = None, what: str = "file") -> Iterator[io.BufferedReader]:
    """Open ``path`` for reading only if it is a regular file (at most ``max_bytes``).

    The file is opened non-blocking and checked on the open descriptor, so a FIFO or
    a device (``/dev/zero``) is refused at once instead of blocking or filling memory,
    even if it replaced the file after an earlier check.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise
    except IsADirectoryError:
        raise DatasetError(f"{path}: is a directory, expected a {what}") from None
    except OSError as exc:
        raise DatasetError(f"{path}: cannot open the {what} ({exc.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise DatasetError(f"{path}: is {file_kind(st.st_mode)}, expected a {what}; only regular files are read")
        if max_bytes is not None and st.st_size > max_bytes:
            raise DatasetError(f"{path}: {st.st_size} bytes is over the limit of {max_bytes} bytes for a {what}")
        os.set_blocking(fd, True)
        fh = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with fh:
        yield fh


def read_regular(path: Path, max_bytes: int, what: str = "file") -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (see :func:`open_regular`)."""
    with open_regular(path, max_bytes, what) as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:  # it grew after the size check
        raise DatasetError(f"{path}: over the limit of {max_bytes} bytes for a {what}")
    return data


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open_regular(path) as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def check_file_name(name: str, what: str) -> str:
    """``name`` if it is one plain file name (no separator, no '..', no control character), else DatasetError.

    Names built from table values (a C3D key, a dance type, a track id) go
    through this before any file is written under them.
    """
    if (
        not isinstance(name, str)
        or not name
        or name in (".", "..")
        or name.startswith(".")
        or len(name.encode("utf-8", "surrogatepass")) > 255
        or "/" in name
        or "\\" in name
        or _CONTROL.search(name)
        or ":" in name
    ):
        raise DatasetError(
            f"{what} {printable(repr(name))} cannot be used as a file name (it must be one plain name, without '/', "
            "'\\', ':', a leading '.' or control characters)"
        )
    return name


_TITLE_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")  # C0 (tab and line breaks too), DEL and C1


def check_title(text: str, what: str) -> str:
    """``text`` if it can be a title or name shown to people (one line, no control character), else DatasetError.

    Titles reach terminals, the dataset card's YAML header and the app: a control character there moves the
    cursor, changes colours, breaks the header or hides what follows it.
    """
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:  # bytes that were no UTF-8 (a command-line argument), as surrogates
        raise DatasetError(
            f"{what} {printable(repr(text))} is not UTF-8 text (at character {exc.start + 1}); nothing was written"
        ) from None
    found = _TITLE_CONTROL.search(text)
    if found:
        raise DatasetError(
            f"{what} {printable(repr(text))} holds a control character (U+{ord(found.group()):04X} at character "
            f"{found.start() + 1}); nothing was written: give it as one line of printable text"
        )
    return text


def inside(root: Path, *parts: str, what: str = "name") -> Path:
    """``root/parts...``, refused unless every part is a plain name and the result stays inside ``root``."""
    for part in parts:
        check_file_name(part, what)
    path = Path(root).joinpath(*parts)
    base = Path(root).resolve()
    if not path.resolve().is_relative_to(base):
        raise DatasetError(f"{what} {printable(repr('/'.join(parts)))} would write outside {root}")
    return path


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _tmp_prefix(path: Path) -> str:
    # The writer's pid in the name lets the next writer tell a killed writer's
    # leftovers from a live writer's file in flight (see clean_stale_tmp).
    return f".{path.name}.{os.getpid()}."


_TMP_NAME = re.compile(r"^\..+\.(\d+)\.[^.]+\.tmp(\.c3d)?$")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale_tmp(directory: Path) -> int:
    """Remove temporary files that killed writers left in ``directory``; returns how many.

    A file is stale when the process named in it is gone (or, where that cannot
    be told, when it is older than STALE_TMP_S).
    """
    n = 0
    try:
        entries = list(os.scandir(directory))
    except (FileNotFoundError, NotADirectoryError):
        return 0
    now = time.time()
    for e in entries:
        m = _TMP_NAME.match(e.name)
        if not m or not e.is_file(follow_symlinks=False):
            continue
        pid = int(m.group(1))
        try:
            old = now - e.stat(follow_symlinks=False).st_mtime > STALE_TMP_S
        except FileNotFoundError:
            continue
        if (pid != os.getpid() and not _pid_alive(pid)) or old:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(e.path)
                n += 1
    return n


def current_umask() -> int:
    """The process's umask, read without changing it where the system allows (Linux /proc)."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)  # elsewhere the only way to read it is to set it; put it straight back
    os.umask(mask)
    return mask


def share_like_open(fd_or_path: int | str | Path, directory: bool = False) -> None:
    """Give a file made by ``tempfile`` (always 0600, or 0700 for a directory) the mode that
    ``open``/``mkdir`` would have given it: 0666 (0777) less the umask. Colleagues on a shared
    server then read a dataset as they read any other file of its owner."""
    mode = (0o777 if directory else 0o666) & ~current_umask()
    if isinstance(fd_or_path, int):
        os.fchmod(fd_or_path, mode)
    else:
        os.chmod(fd_or_path, mode)


def atomic_write_bytes(path: Path, data: bytes, mode: int | None = None) -> None:
    """Write ``data`` to ``path`` via a temp file, fsync and rename (never half-written). ``mode`` (e.g. 0o600 for a
    file only its owner may read) replaces the mode the umask gives."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(path), suffix=".tmp", dir=path.parent)
    try:
        if mode is None:
            share_like_open(fd)
        else:
            os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def check_output_path(path: Path, folder: bool = False) -> None:
    """Refuse, before any work, an output path that cannot be written: a folder where a file goes (or the reverse),
    or a file where one of its folders would be."""
    p = Path(path)
    if p.is_dir() and not folder:
        raise DatasetError(f"{p}: is a folder; give a file name")
    if p.is_file() and folder:
        raise DatasetError(f"{p}: is a file, where a folder is needed")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise DatasetError(f"{parent}: is a file, where a folder is needed")
            return


@contextlib.contextmanager
def atomic_output(path: Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside ``path`` for a writer that needs a file name (ezc3d, copies);
    on success it is fsynced and renamed to ``path``, on error removed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(path), suffix=suffix, dir=path.parent)
    try:
        share_like_open(fd)
    finally:
        os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@dataclass(frozen=True)
class TableEntry:
    path: str
    rows: int
    sha256: str
    bytes: int


@dataclass
class Manifest:
    revision: int
    updated_at: str
    tables: dict[str, TableEntry]
    message: str = ""
    import_report: dict[str, Any] | None = None
    format_version: int = FORMAT_VERSION
    title: str | None = None  # for the dataset card
    license: str | None = None  # SPDX identifier, for the dataset card
    dance_types: tuple[DanceType, ...] = ()  # declared beyond the release's C, R, T, W

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "format_version": self.format_version,
            "revision": self.revision,
            "updated_at": self.updated_at,
            "message": self.message,
            "tables": {k: vars(v) for k, v in self.tables.items()},
        }
        if self.import_report is not None:
            out["import_report"] = self.import_report
        if self.title is not None:
            out["title"] = self.title
        if self.license is not None:
            out["license"] = self.license
        if self.dance_types:
            out["dance_types"] = [d.to_json() for d in self.dance_types]
        return out

    @property
    def checksum(self) -> str:
        """One checksum of every table's content: the dataset version models record."""
        h = hashlib.sha256()
        for name in sorted(self.tables):
            h.update(f"{name}:{self.tables[name].sha256}\n".encode())
        return h.hexdigest()


def parse_manifest(path: Path) -> Manifest:
    """Read and check ``dataset.json``; raises DatasetError naming the problem."""
    try:
        raw = json.loads(read_regular(path, MAX_MANIFEST_BYTES, "dataset manifest").decode("utf-8"))
    except FileNotFoundError:
        raise DatasetError(
            f"{path}: no dataset manifest here; is this a dataset directory? (create one with 'choreo demo' or "
            "'choreo import-choreonet')"
        ) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc})") from None
    except (RecursionError, ValueError) as exc:  # nesting too deep, an integer of thousands of digits
        raise DatasetError(f"{path}: not a usable manifest ({str(exc)[:200]})") from None
    errors = sorted(schemas.validator("manifest").iter_errors(raw), key=lambda e: list(e.path))
    if errors:
        e = errors[0]
        where = "/".join(str(p) for p in e.path) or "(top level)"
        raise DatasetError(f"{path}: field '{where}' breaks schemas/manifest.schema.json: {e.message}")
    tables = {k: TableEntry(**v) for k, v in raw["tables"].items()}
    for k, e in tables.items():
        if e.rows > MAX_TABLE_ROWS:
            raise DatasetError(f"{path}: table '{k}' claims {e.rows} rows, over the limit of {MAX_TABLE_ROWS}")
    unknown = sorted(set(tables) - set(TABLES))
    if unknown:
        raise DatasetError(f"{path}: unknown tables {unknown}; this toolkit knows {list(TABLES)}")
    return Manifest(
        revision=raw["revision"],
        updated_at=raw["updated_at"],
        tables=tables,
        message=raw.get("message", ""),
        import_report=raw.get("import_report"),
        format_version=raw["format_version"],
        title=raw.get("title"),
        license=raw.get("license"),
        dance_types=_parse_dance_types(path, raw.get("dance_types", [])),
    )


def _parse_dance_types(path: Path, raw: list[dict[str, Any]]) -> tuple[DanceType, ...]:
    """The manifest's declared dance types (already schema-checked), with their meaning checked."""
    out: list[DanceType] = []
    for i, d in enumerate(raw):
        t = DanceType(
            code=d["code"],
            name=d["name"],
            beats_per_bar=int(d["beats_per_bar"]),
            min_bpm=float(d["min_bpm"]),
            max_bpm=float(d["max_bpm"]),
        )
        problem = _dance_type_problem(t, out)
        if problem:
            raise DatasetError(f"{path}: dance_types[{i}] {problem}")
        out.append(t)
    return tuple(out)


def _dance_type_problem(t: DanceType, before: list[DanceType] | tuple[DanceType, ...]) -> str | None:
    """Why ``t`` cannot be declared after ``before`` (None if it can); the rules the schema cannot state."""
    if t.code in DANCE_TYPES:
        return f"declares {t.code!r}, a dance type of the release ({DANCE_TYPES[t.code]}); declare only new codes"
    if not (math.isfinite(t.min_bpm) and math.isfinite(t.max_bpm)):  # NaN passes the schema's "above 0"
        return f"({t.code}): the tempo range {t.min_bpm:g}:{t.max_bpm:g} bpm is not two finite numbers"
    if t.min_bpm >= t.max_bpm:
        return f"({t.code}): min_bpm {t.min_bpm:g} is not below max_bpm {t.max_bpm:g}"
    if any(o.code == t.code for o in before):
        return f"declares {t.code!r} a second time"
    return None


def _parquet_bytes(table: str, df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    pq.write_table(to_arrow(table, df), buf, compression="zstd")
    return buf.getvalue()


class Dataset:
    """A dataset directory. Reads are snapshots of one manifest; writes go through :meth:`transaction`."""

    def __init__(self, root: Path | str):
        self.root = Path(root)
        self.manifest_path = self.root / MANIFEST_NAME

    # -- opening -------------------------------------------------------------------
    @classmethod
    def open(cls, root: Path | str) -> "Dataset":
        ds = cls(root)
        if not ds.root.is_dir():
            raise DatasetError(f"{ds.root}: no such dataset directory")
        parse_manifest(ds.manifest_path)
        return ds

    @classmethod
    def create(cls, root: Path | str, message: str = "create dataset") -> "Dataset":
        """Create an empty dataset (every table present with no rows)."""
        ds = cls(root)
        if ds.manifest_path.exists():
            raise DatasetError(f"{ds.manifest_path}: a dataset already exists here")
        ds.root.mkdir(parents=True, exist_ok=True)
        with ds.lock():
            manifest = Manifest(revision=0, updated_at=utc_now(), tables={}, message=message)
            for table in TABLES:
                manifest.tables[table] = ds._write_table_file(table, empty_frame(table))
            atomic_write_bytes(ds.manifest_path, (json.dumps(manifest.to_json(), indent=2) + "\n").encode())
            ds.write_card(manifest)
        return ds

    @classmethod
    def open_or_create(cls, root: Path | str) -> "Dataset":
        ds = cls(root)
        return cls.open(root) if ds.manifest_path.exists() else cls.create(root)

    # -- reading -------------------------------------------------------------------
    def manifest(self) -> Manifest:
        return parse_manifest(self.manifest_path)

    def read(self, table: str, manifest: Manifest | None = None, raw: bool = False) -> pd.DataFrame:
        """A table as typed DataFrame; ``raw`` returns it as stored, for the validator to judge."""
        return self.read_tables([table], manifest, raw)[table]

    def read_tables(
        self, tables: list[str] | None = None, manifest: Manifest | None = None, raw: bool = False
    ) -> dict[str, pd.DataFrame]:
        """Typed DataFrames of a consistent snapshot (one manifest) of the dataset."""
        names = list(TABLES) if tables is None else tables
        for attempt in range(3):
            m = manifest or self.manifest()
            try:
                return {name: self._read_table_file(name, m, raw) for name in names}
            except FileNotFoundError as exc:
                # A writer removed files of an older revision between our manifest read
                # and the file read; a fresh manifest points at files that exist.
                if manifest is not None or attempt == 2:
                    raise DatasetError(
                        f"{exc.filename or exc}: a table file named by the manifest is missing; "
                        "restore it, or run 'choreo validate' for details"
                    ) from None
                time.sleep(0.05)
        raise AssertionError("unreachable")

    def _read_table_file(self, table: str, m: Manifest, raw: bool = False) -> pd.DataFrame:
        entry = m.tables.get(table)
        if entry is None:
            return empty_frame(table)
        path = self.resolve(entry.path)
        if not path.exists():
            raise FileNotFoundError(path)
        rows = self.table_rows(table, m)
        if rows != entry.rows:
            # Checked from the footer before decoding: a small file can expand to
            # millions of rows, and the manifest's count bounds what is read.
            raise DatasetError(
                f"{path}: table '{table}' holds {rows} rows but the manifest says {entry.rows}; run 'choreo validate' "
                "for details"
            )
        try:
            with open_regular(path, what=f"Parquet file of table '{table}'") as fh:
                tab = pq.read_table(fh)
        except (pa.ArrowInvalid, OSError) as exc:
            if isinstance(exc, FileNotFoundError):
                raise
            raise DatasetError(f"{path}: table '{table}' is not a readable Parquet file ({exc})") from None
        tab = upgrade_arrow(table, tab)  # files of earlier toolkit versions read in today's types
        df = from_arrow(table, tab)
        if raw:
            return df
        if tab.schema.remove_metadata() != arrow_schema(table).remove_metadata():
            raise DatasetError(
                f"{path}: table '{table}' does not have the columns and types of schemas/{table}.schema.json; run "
                "'choreo validate' for details"
            )
        return df

    def table_rows(self, table: str, m: Manifest) -> int:
        """Rows of a table file as its Parquet footer states them, read without decoding the data.

        Refuses (DatasetError) a file whose stated uncompressed size is over MAX_TABLE_BYTES.
        """
        path = self.resolve(m.tables[table].path)
        try:
            with open_regular(path, what=f"Parquet file of table '{table}'") as fh:
                meta = pq.ParquetFile(fh).metadata
        except FileNotFoundError:
            raise
        except (pa.ArrowInvalid, OSError) as exc:
            raise DatasetError(f"{path}: table '{table}' is not a readable Parquet file ({exc})") from None
        size = sum(meta.row_group(i).total_byte_size for i in range(meta.num_row_groups))
        if size > MAX_TABLE_BYTES or meta.num_rows > MAX_TABLE_ROWS:
            raise DatasetError(
                f"{path}: table '{table}' expands to {meta.num_rows} rows and {size} bytes, over the limits "
                f"({MAX_TABLE_ROWS} rows, {MAX_TABLE_BYTES} bytes)"
            )
        return int(meta.num_rows)

    def table_path(self, table: str, m: Manifest | None = None) -> Path:
        return self.resolve((m or self.manifest()).tables[table].path)

    # -- files ---------------------------------------------------------------------
    def resolve(self, rel: str) -> Path:
        """Absolute path of a dataset-relative path; refuses anything outside the dataset."""
        if not rel or rel.startswith(("/", "\\")) or "\\" in rel or (len(rel) > 1 and rel[1] == ":"):
            raise DatasetError(f"{self.root}: file reference {rel!r} is not a relative path inside the dataset")
        root = self.root.resolve()
        path = (root / rel).resolve()
        if not path.is_relative_to(root):
            raise DatasetError(f"{self.root}: file reference {rel!r} escapes the dataset directory")
        return path

    def store_file(self, src: Path, folder: str, suffix: str, created: list[Path] | None = None) -> tuple[str, str]:
        """Copy ``src`` into ``folder/<sha256><suffix>`` (skipped when present). Returns (rel path, sha256).

        ``src`` must be a regular file; it is hashed from the bytes copied, so the
        stored file is the one hashed. Paths this call creates are appended to
        ``created`` (for a caller that must remove what it made on failure).
        """
        dst_dir = self.resolve(folder)
        dst_dir.mkdir(parents=True, exist_ok=True)
        check_file_name(f"x{suffix}", "file suffix")
        h = hashlib.sha256()
        with open_regular(Path(src)) as fh:
            fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(dst_dir / "incoming"), suffix=".tmp", dir=dst_dir)
            try:
                share_like_open(fd)
                with os.fdopen(fd, "wb") as out:
                    while block := fh.read(1 << 20):
                        h.update(block)
                        out.write(block)
                    out.flush()
                    os.fsync(out.fileno())
                digest = h.hexdigest()
                rel = f"{folder}/{digest}{suffix.lower()}"
                dst = self.resolve(rel)
                if dst.exists() and dst.stat().st_size == os.stat(tmp).st_size:
                    os.unlink(tmp)  # already stored
                    return rel, digest
                os.replace(tmp, dst)
            except BaseException:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp)
                raise
        _fsync_dir(dst.parent)
        if created is not None:
            created.append(dst)
        return rel, digest

    def store_bytes(self, data: bytes, folder: str, suffix: str) -> tuple[str, str]:
        digest = hashlib.sha256(data).hexdigest()
        rel = f"{folder}/{digest}{suffix.lower()}"
        dst = self.resolve(rel)
        if not dst.exists():
            atomic_write_bytes(dst, data)
        return rel, digest

    def write_blob(self, rel: str, data: bytes) -> None:
        """Write a file at a dataset-relative path atomically (caches keyed by name, e.g. features)."""
        atomic_write_bytes(self.resolve(rel), data)

    def read_bytes(self, rel: str) -> bytes:
        """A stored file's content (e.g. audio for a player)."""
        path = self.resolve(rel)
        try:
            with open_regular(path) as fh:
                return fh.read()
        except FileNotFoundError:
            raise DatasetError(f"{path}: file is missing") from None

    def read_parquet(self, rel: str) -> pd.DataFrame:
        """A Parquet file of the dataset that is not a table (e.g. cached features)."""
        path = self.resolve(rel)
        try:
            with open_regular(path, what="Parquet file") as fh:
                return pq.read_table(fh).to_pandas()
        except FileNotFoundError:
            raise DatasetError(f"{path}: file is missing; re-run the command that computes it") from None
        except (pa.ArrowInvalid, OSError) as exc:
            raise DatasetError(f"{path}: not a readable Parquet file ({exc})") from None

    # -- accounts ------------------------------------------------------------------
    # A file beside the tables, outside the manifest (so no card lists it and no export copies it), readable by its
    # owner only: password hashes and session token hashes. choreo.dataset.accounts reads and changes it, its
    # read-modify-write under the writers' lock.
    @property
    def accounts_path(self) -> Path:
        return self.root / ACCOUNTS_NAME

    def read_accounts_file(self) -> bytes | None:
        """The accounts file's bytes, or None when the dataset has none (it has no accounts)."""
        try:
            return read_regular(self.accounts_path, MAX_ACCOUNTS_BYTES, "accounts file")
        except FileNotFoundError:
            return None

    def write_accounts_file(self, data: bytes) -> None:
        """Replace the accounts file atomically, mode 0600; the caller holds :meth:`lock` around its read and this."""
        atomic_write_bytes(self.accounts_path, data, mode=0o600)

    # -- working copies ------------------------------------------------------------
    # Files beside the tables, not in the manifest: a person's edits between two revisions.
    # Written atomically under the writers' lock, so a commit of the revision and the
    # removal of the copy never interleave with another tab's write of it.
    def _working_path(self, choreography_id: str, person_file: str) -> Path:
        return inside(self.root, WORKING_DIR, choreography_id, person_file, what="working copy")

    def write_working_copy(self, choreography_id: str, person_file: str, data: bytes) -> None:
        with self.lock():
            atomic_write_bytes(self._working_path(choreography_id, person_file), data)

    def read_working_copy(self, choreography_id: str, person_file: str) -> bytes | None:
        path = self._working_path(choreography_id, person_file)
        try:
            return read_regular(path, MAX_WORKING_BYTES, "working copy")
        except FileNotFoundError:
            return None

    def remove_working_copy(self, choreography_id: str, person_file: str) -> bool:
        with self.lock():
            path = self._working_path(choreography_id, person_file)
            try:
                path.unlink()
            except FileNotFoundError:
                return False
            with contextlib.suppress(OSError):  # the dance's folder goes with its last copy
                path.parent.rmdir()
            return True

    # -- writing -------------------------------------------------------------------
    def lock(self, timeout_s: float | None = None) -> contextlib.AbstractContextManager:
        """The writers' lock (waiting up to ``timeout_s``, default ``LOCK_TIMEOUT_S`` read at the call). Re-entrant
        within a process (one lock object per path), so a writer holding it (a first import) can run transactions
        inside it."""
        timeout_s = LOCK_TIMEOUT_S if timeout_s is None else timeout_s
        path = self.root / LOCK_NAME
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise DatasetError(
                f"{path}: the lock file is {'a link' if path.is_symlink() else file_kind(path.stat().st_mode)}; "
                "remove it (no writer holds a lock that is not a regular file) and try again"
            )
        lock = FileLock(str(path), is_singleton=True)

        @contextlib.contextmanager
        def held() -> Iterator[None]:
            try:
                lock.acquire(timeout=timeout_s)
            except Timeout:
                raise ConflictError(
                    f"{self.root}: another writer has held the dataset lock for over {timeout_s:.0f} s; try again "
                    "when it is done"
                ) from None
            except OSError as exc:
                raise DatasetError(f"{path}: cannot take the dataset lock ({exc.strerror or exc})") from None
            try:
                yield
            finally:
                lock.release()

        return held()

    def lock_busy(self) -> bool:
        """Whether another writer holds the lock now (another process, or another thread of this one): a writer about
        to wait for it can say so first. A look, not a reservation: the lock may be free or taken a moment later."""
        path = self.root / LOCK_NAME
        if not path.is_file() or path.is_symlink():
            return False
        # Its own open file, not the process's shared lock object: flock then conflicts with any other holder.
        probe = FileLock(str(path), is_singleton=False, thread_local=False)
        try:
            probe.acquire(timeout=0)
        except Timeout:
            return True
        except OSError:
            return False
        probe.release()
        return False

    def clean_leftovers(self) -> int:
        """Remove temporary files of killed writers (under the lock, by the next writer)."""
        n = clean_stale_tmp(self.root)
        for folder in (TABLE_DIR, "audio", "c3d", "skeleton", "features"):
            n += clean_stale_tmp(self.root / folder)
        with contextlib.suppress(FileNotFoundError, NotADirectoryError):
            for sub in (self.root / "features").iterdir():  # features/<xx>/
                if sub.is_dir() and not sub.is_symlink():
                    n += clean_stale_tmp(sub)
        with contextlib.suppress(FileNotFoundError, NotADirectoryError):
            for sub in (self.root / WORKING_DIR).iterdir():  # working/<dance>/
                if sub.is_dir() and not sub.is_symlink():
                    n += clean_stale_tmp(sub)
        return n

    def _write_table_file(self, table: str, df: pd.DataFrame, checked: bool = False) -> TableEntry:
        if not checked:
            findings = check_table(table, df, f"table '{table}'")
            if findings:
                raise InvalidTableError(table, findings)
        data = _parquet_bytes(table, df)
        digest = hashlib.sha256(data).hexdigest()
        rel = f"{TABLE_DIR}/{table}.{digest[:16]}.parquet"
        path = self.resolve(rel)
        if not path.exists():
            atomic_write_bytes(path, data)
        return TableEntry(path=rel, rows=len(df), sha256=digest, bytes=len(data))

    @contextlib.contextmanager
    def transaction(
        self, message: str, expected_revision: int | None = None, timeout_s: float | None = None
    ) -> Iterator["Transaction"]:
        """Read-check-write under the lock; commits on normal exit, writes nothing on error."""
        with self.lock(timeout_s):
            base = self.manifest()
            self.clean_leftovers()
            if expected_revision is not None and base.revision != expected_revision:
                raise ConflictError(
                    f"{self.manifest_path}: the dataset is at revision {base.revision} ({base.message!r}, "
                    f"{base.updated_at}) "
                    f"but this change was made on revision {expected_revision}; nothing was saved. Reload and apply "
                    "the change again."
                )
            txn = Transaction(self, base)
            yield txn
            if txn.staged or txn.import_report is not None or txn.metadata:
                self._commit(base, txn, txn.message or message)

    def _commit(self, base: Manifest, txn: "Transaction", message: str) -> None:
        tables = dict(base.tables)
        for table, df in txn.staged.items():
            tables[table] = self._write_table_file(table, df, checked=True)
        manifest = dataclasses.replace(
            base,
            revision=base.revision + 1,
            updated_at=utc_now(),
            tables=tables,
            message=message,
            import_report=txn.import_report if txn.import_report is not None else base.import_report,
            **txn.metadata,
        )
        atomic_write_bytes(self.manifest_path, (json.dumps(manifest.to_json(), indent=2) + "\n").encode())
        txn.committed = manifest
        self._collect_garbage(manifest)
        # After the commit point: the card is derived from the manifest, and a writer killed
        # here leaves a card one revision old, which the next commit or 'choreo validate' rewrites.
        self.write_card(manifest)

    # -- the dataset card ------------------------------------------------------------
    @property
    def card_path(self) -> Path:
        return self.root / CARD_NAME

    def card_text(self, manifest: Manifest | None = None) -> str:
        """The card for ``manifest`` (default: the current one), keeping text a person added below its end mark."""
        existing = None
        with contextlib.suppress(FileNotFoundError, DatasetError, UnicodeDecodeError):
            existing = read_regular(self.card_path, MAX_MANIFEST_BYTES, "dataset card").decode("utf-8")
        return build_card(manifest or self.manifest(), existing)

    def write_card(self, manifest: Manifest | None = None) -> bool:
        """Write README.md if it differs from what ``manifest`` gives; returns whether it was written."""
        text = self.card_text(manifest)
        with contextlib.suppress(FileNotFoundError, DatasetError, UnicodeDecodeError):
            if read_regular(self.card_path, MAX_MANIFEST_BYTES, "dataset card").decode("utf-8") == text:
                return False
        atomic_write_bytes(self.card_path, text.encode("utf-8"))
        return True

    def refresh_card(self) -> str | None:
        """Bring the card up to date under the lock (``choreo validate``); returns why it could not, or None.

        A read-only checkout or a lock held by another writer is not an error of the dataset:
        the caller reports the reason as a note."""
        try:
            with self.lock(timeout_s=2.0):
                self.write_card()
        except (ConflictError, DatasetError) as exc:
            return str(exc)
        except OSError as exc:
            return f"{self.card_path}: cannot write the dataset card ({exc.strerror or exc})"
        return None

    def set_card(self, title: str | None = None, license: str | None = None) -> Manifest:
        """Record the card's title and licence in the manifest (a commit); returns the new manifest."""
        if title is not None:
            check_title(title, "dataset title")
        with self.transaction(
            "dataset card: " + ", ".join(k for k, v in (("title", title), ("license", license)) if v is not None)
        ) as txn:
            if title is not None:
                txn.metadata["title"] = title
            if license is not None:
                txn.metadata["license"] = license
        return txn.committed or self.manifest()

    def declare_dance_type(self, t: DanceType) -> Manifest:
        """Add ``t`` to the manifest's declared dance types (a commit); returns the new manifest.

        Checked as the manifest parser checks it (the manifest schema's item, then a release
        code, a reversed tempo range or a code declared already is refused), so nothing written
        can make the manifest unreadable."""
        check_title(t.name, f"dance type {printable(repr(t.code))}: name")
        item = schemas.load("manifest")["properties"]["dance_types"]["items"]
        errors = sorted(schemas.validator(item).iter_errors(t.to_json()), key=lambda e: list(e.path))
        if errors:
            where = "/".join(str(p) for p in errors[0].path) or "(the entry)"
            raise DatasetError(
                f"{self.manifest_path}: dance type {printable(repr(t.code))}: {where} is not usable: "
                f"{errors[0].message}"
            )
        if t.beats_per_bar < 2:  # a manifest may hold one (older declarations), a new one may not: nothing extracts it
            raise DatasetError(
                f"{self.manifest_path}: dance type {printable(repr(t.code))}: beats_per_bar is not usable: "
                f"{t.beats_per_bar} is less than the minimum of 2 (the downbeat tracker's bar has two beats or more)"
            )
        with self.transaction(f"declare dance type {t.code} ({t.name})") as txn:
            problem = _dance_type_problem(t, txn.base.dance_types)
            if problem:
                raise DatasetError(f"{self.manifest_path}: the new dance type {problem}")
            txn.metadata["dance_types"] = (*txn.base.dance_types, t)
        return txn.committed or self.manifest()

    def _collect_garbage(self, manifest: Manifest) -> None:
        keep = {Path(e.path).name for e in manifest.tables.values()}
        for p in (self.root / TABLE_DIR).glob("*"):
            if p.name not in keep and (p.suffix == ".parquet" or p.name.endswith(".tmp")):
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()


@dataclass
class Transaction:
    """Tables staged for one commit; reads see the base manifest plus what is staged."""

    ds: Dataset
    base: Manifest
    staged: dict[str, pd.DataFrame] = field(default_factory=dict)
    import_report: dict[str, Any] | None = None
    metadata: dict[str, Any] = field(default_factory=dict)  # manifest fields to change (title, license, dance_types)
    committed: Manifest | None = None
    message: str | None = None  # the commit's message, where it is known only inside (an id chosen here)
    _cache: dict[str, pd.DataFrame] = field(default_factory=dict)

    def read(self, table: str) -> pd.DataFrame:
        if table in self.staged:
            return self.staged[table]
        if table not in self._cache:
            self._cache[table] = self.ds.read(table, self.base)
        return self._cache[table]

    def write(self, table: str, df: pd.DataFrame) -> None:
        """Stage a whole table; it is schema-checked now so the error points at this call."""
        try:
            df = coerce_frame(table, df.reset_index(drop=True))
        except ValueError as exc:
            raise InvalidTableError(table, [Finding("error", "schema.type", table, "*", str(exc))]) from None
        findings = check_table(table, df, f"table '{table}'")
        if findings:
            raise InvalidTableError(table, findings)
        self.staged[table] = df
