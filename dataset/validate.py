"""The one validation entry point: :func:`validate` checks a dataset, schema first, then meaning.

Stages, in order: the manifest (checksums, row counts), each table against its
JSON Schema, keys and duplicates, references between tables, time (contiguous
steps, spans inside the audio, tempo, beat grids), agreement (a step's beats
against its clip's), coverage (CAUs with no usable motion), and the files
themselves (present, checksum, audio decoding to its stated length).

Meaning checks look at the *current* revision of each choreography; older
revisions are history and only schema-checked. Every code is listed in
:data:`CODES` with its severity and what it means.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from choreo.dataset.choreography import latest
from choreo.dataset.findings import Finding, Severity, sort_findings
from choreo.dataset.media import MediaError, probe_audio
from choreo.dataset.records import PRIMARY_KEYS, TABLES, DanceType, known_dance_types
from choreo.dataset.schema import check_table, coerce_frame, empty_frame
from choreo.dataset.store import Dataset, DatasetError, sha256_file
from choreo.dataset.timebase import MIN_AUDIO_S, implied_tempo_bpm

if TYPE_CHECKING:
    from choreo.dataset.music.align import Alignment

CODES: dict[str, tuple[Severity, str]] = {
    "manifest.checksum": (
        "error",
        "a table file's SHA-256 differs from the manifest's (edited or damaged outside the toolkit)",
    ),
    "manifest.rows": ("error", "a table's row count differs from the manifest's"),
    "schema.column_missing": ("error", "a table lacks a column of its schema"),
    "schema.column_unknown": ("error", "a table has a column its schema does not define"),
    "schema.null": ("error", "a required cell is empty"),
    "schema.type": ("error", "a cell has the wrong type"),
    "schema.enum": ("error", "a cell is not one of the allowed values (e.g. an unknown dance type)"),
    "schema.minimum": ("error", "a number is below its minimum (e.g. a negative frame)"),
    "schema.min_length": ("error", "a text cell is empty"),
    "schema.pattern": ("error", "a text cell has the wrong form (e.g. a path escaping the dataset)"),
    "schema.format": (
        "error",
        "a cell breaks its schema's format (a date-time that is no real time, e.g. 30 February)",
    ),
    "key.duplicate": ("error", "two rows share a primary key"),
    "dup.cau_clips": ("warning", "a CAU has several clips that disagree or compete"),
    "dup.clip_range": ("warning", "two clips cover the same frames of the same file"),
    "dup.dance_sequence": ("warning", "two dances have the same CAU sequence"),
    "dup.dance_same_track": ("warning", "one annotator has two dances of the same track"),
    "empty.cell": ("error", "a cell the toolkit needs is empty (e.g. a clip without beats)"),
    "ref.track": ("error", "a choreography names a track that does not exist"),
    "ref.dance_type": ("error", "a choreography's dance type differs from its track's"),
    "ref.dance_type_unknown": (
        "error",
        "a track, CAU or choreography names a dance type that is neither the release's (C, R, T, W) nor declared in "
        "the manifest",
    ),
    "ref.no_steps": ("error", "a choreography revision has no steps"),
    "ref.steps_orphan": ("error", "steps belong to no choreography revision"),
    "ref.cau": ("error", "a step names a CAU the library does not have"),
    "ref.cau_type": ("error", "a step's CAU belongs to another dance type"),
    "ref.clip_cau": ("error", "a clip names a CAU the library does not have"),
    "ref.clip_c3d": ("error", "a clip names a C3D file the dataset does not have"),
    "ref.beats_track": ("error", "a beat grid belongs to no track"),
    "clip.range": ("error", "a clip's frame range is reversed or beyond its C3D file"),
    "clip.special": ("warning", "a special or no-motion token has a motion clip"),
    "clip.overlap": ("warning", "two clips of one file overlap"),
    "clip.half_rate": ("warning", "the release's half-rate frames disagree with the clip's frames"),
    "clip.frame_rate": ("warning", "a clip's frame rate differs from its file's"),
    "time.position": ("error", "step positions are not 0, 1, 2, ..."),
    "time.first_beat": ("error", "the first step does not start at dance beat 0"),
    "time.gap": ("error", "steps leave beats uncovered (waits must be NIL steps)"),
    "time.overlap": ("error", "steps overlap in beats"),
    "time.nil_beats": ("error", "a NIL step lasts other than one beat"),
    "time.span": ("error", "a dance ends before it starts"),
    "time.beyond_audio": ("error", "a dance starts or ends after the audio ends"),
    "time.tempo": (
        "warning",
        "a dance's beats imply a tempo far from its dance type's (tempo octave suspected when about 2x or 0.5x)",
    ),
    "time.grid_order": ("error", "a beat grid is not numbered 0..n-1 in increasing time"),
    "time.grid_beyond_audio": ("error", "a beat lies after the audio ends"),
    "time.grid_budget": (
        "warning",
        "a dance's beat budget does not fit the beats of the grid in its span (tempo octave suspected when about 2x "
        "or 0.5x)",
    ),
    "align.start_offset": (
        "info",
        "a dance starts off the grid's beats but is placed without doubt: more than a quarter beat from the nearest "
        "beat, or before the music's first beat with its steps fitting the grid from there",
    ),
    "align.start_off_grid": (
        "warning",
        "a dance starts more than half a beat before the grid's first beat (or after its last) and its steps do not "
        "fit the grid from there",
    ),
    "align.beyond_grid": (
        "warning",
        "placed beat by beat on the grid, a dance runs past the grid's last beat (annotation beyond the audio)",
    ),
    "agree.step_beats": ("warning", "a step's beats differ from its CAU's clip"),
    "agree.library_beats": ("warning", "the library's beats for a CAU differ from its clip's"),
    "agree.clip_tempo": ("warning", "a clip's frames per beat imply a tempo far from its dance type's"),
    "coverage.no_motion": ("warning", "a CAU used in dances has no usable motion clip"),
    "coverage.declared_no_motion": ("info", "a declared no-motion token is used (no clip expected)"),
    "coverage.unused": ("info", "a CAU of the library is used by no dance"),
    "file.path": ("error", "a file reference is absolute or escapes the dataset directory"),
    "file.missing": ("warning", "a file was absent at import and has no stored copy"),
    "file.deleted": ("error", "a file the dataset stored is gone from disk"),
    "file.not_regular": ("error", "a stored file is a FIFO, device or directory instead of a regular file"),
    "file.checksum": ("error", "a file's SHA-256 differs from the recorded one"),
    "file.audio_unreadable": ("error", "an audio file does not decode"),
    "file.audio_length": ("error", "audio decodes to a length other than the track's duration_s"),
    "file.audio_truncated": ("error", "audio decodes to much less (or more) than its header claims"),
    "file.audio_stream_size": (
        "info",
        "an MP3's Xing header counts a stream size more than 1% off the file's (cut short or added to); its length "
        "is measured by decoding",
    ),
    "file.audio_short": ("warning", "audio is shorter than the 10 s music window the CAU models encode"),
    "file.c3d_unreadable": ("error", "a stored C3D file no longer reads (truncated, damaged)"),
    "file.c3d_mismatch": ("error", "a stored C3D file's frames, markers or frame rate differ from its c3d_files row"),
}

TEMPO_TOLERANCE = 1.4  # ratio to the type's median beyond which a tempo is flagged
OCTAVE_BANDS = ((1.7, 2.3), (0.43, 0.59))
AUDIO_LENGTH_TOLERANCE_S = 0.5
TRUNCATION_TOLERANCE_S = 1.0
END_TOLERANCE_S = 0.05
MIN_DANCES_FOR_TEMPO = 3


@dataclass
class Report:
    findings: list[Finding]
    rows_checked: int
    elapsed_s: float
    dataset_revision: int
    stages_s: dict[str, float] = field(default_factory=dict)

    def count(self, severity: str) -> int:
        return sum(f.severity == severity for f in self.findings)

    def exit_code(self, strict: bool = False) -> int:
        if self.count("error") or (strict and self.count("warning")):
            return 1
        return 0


class _Collector:
    def __init__(self) -> None:
        self.findings: list[Finding] = []

    def add(self, code: str, table: str, key: str, message: str, fix: str = "") -> None:
        self.findings.append(Finding(CODES[code][0], code, table, key, message, fix))


def _fmt_beats(x: float) -> str:
    return f"{x:.1f}"


def validate(ds: Dataset, *, check_files: bool = True, decode_audio: bool = True, workers: int = 2) -> Report:
    """Validate ``ds``. Raises :class:`DatasetError` when it cannot be read at all (exit code 2)."""
    t0 = time.perf_counter()
    stages: dict[str, float] = {}
    m = ds.manifest()
    out = _Collector()
    tables: dict[str, pd.DataFrame] = {}
    unread: list[str] = []
    for name in TABLES:
        entry = m.tables.get(name)
        if entry is None:  # a table newer than the dataset: empty until something writes it
            tables[name] = empty_frame(name)
            continue
        path = ds.resolve(entry.path)
        if not path.exists():
            raise DatasetError(f"{path}: table file of '{name}' named by the manifest is missing")
        digest = sha256_file(path)
        if digest != entry.sha256:
            out.add(
                "manifest.checksum",
                name,
                entry.path,
                f"file SHA-256 is {digest[:12]}..., the manifest says {entry.sha256[:12]}...",
                "restore the file from version control or re-run the command that wrote it",
            )
        # Rows from the Parquet footer before decoding: a small file can expand to
        # millions of rows; one that disagrees with the manifest is not read at all.
        stored_rows = ds.table_rows(name, m)
        if stored_rows != entry.rows:
            out.add(
                "manifest.rows",
                name,
                entry.path,
                f"file has {stored_rows} rows, the manifest says {entry.rows}; the table was not read",
                "restore the file or re-run the command that wrote it",
            )
            unread.append(name)
            continue
        tables[name] = ds.read(name, m, raw=True)
    stages["read"] = time.perf_counter() - t0
    if unread:  # meaning checks need every table
        return Report(
            sort_findings(out.findings),
            sum(len(df) for df in tables.values()),
            time.perf_counter() - t0,
            m.revision,
            stages,
        )

    t = time.perf_counter()
    structural = False
    for name, df in tables.items():
        found = check_table(name, df, m.tables[name].path if name in m.tables else name)
        out.findings.extend(found)
        # meaning checks need every column with its type, and every required cell
        structural |= any(
            f.code.startswith("schema.column") or f.code in ("schema.type", "schema.null", "schema.format")
            for f in found
        )
    stages["schema"] = time.perf_counter() - t
    rows = sum(len(df) for df in tables.values())
    if structural:  # meaning checks need every column with its type
        return Report(sort_findings(out.findings), rows, time.perf_counter() - t0, m.revision, stages)
    tables = _Tables({name: coerce_frame(name, df) for name, df in tables.items()})

    t = time.perf_counter()
    _check_dance_types(tables, m.dance_types, out)
    stages["dance types"] = time.perf_counter() - t
    for stage, fn in (
        ("keys", _check_keys),
        ("references", _check_references),
        ("time", _check_time),
        ("agreement", _check_agreement),
        ("coverage", _check_coverage),
    ):
        t = time.perf_counter()
        fn(tables, out)
        stages[stage] = time.perf_counter() - t
    if check_files:
        t = time.perf_counter()
        _check_files(ds, tables, out, decode_audio, workers)
        stages["files"] = time.perf_counter() - t
    return Report(sort_findings(out.findings), rows, time.perf_counter() - t0, m.revision, stages)


# -- helpers -----------------------------------------------------------------------


class _Tables(dict):
    """The coerced tables by name, plus what several stages derive from them, computed once.

    At 100,000 dances the current steps are 3 M rows: joining them, ordering them and
    encoding their CAU names is done here once, not in every stage.
    """

    @cached_property
    def step_dances(self) -> tuple[np.ndarray, pd.Index]:
        """All steps' choreography ids encoded once: codes (n_rows,), -1 for an empty cell, and the ids."""
        codes, ids = pd.factorize(self["steps"]["choreography_id"])
        return codes, pd.Index(ids)

    @cached_property
    def current(self) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Current choreography rows and their steps (with the dance's name, type and track joined),
        in dance order: by choreography_id, then position (as a merge and a stable sort would give)."""
        ch = latest(self["choreographies"])
        st = self["steps"]
        codes, ids = self.step_dances
        ch_row = pd.Index(ch["choreography_id"]).get_indexer(ids)  # (n_ids,) row in ch, -1 if none
        at = np.where(codes >= 0, np.r_[ch_row, -1][codes], -1)
        rev = st["revision"].to_numpy(dtype=float, na_value=np.nan)
        ch_rev = np.r_[ch["revision"].to_numpy(dtype=float, na_value=np.nan), np.nan]  # at == -1 reads the NaN
        keep = np.flatnonzero((at >= 0) & (rev == ch_rev[at]))
        id_rank = np.empty(len(ids), np.int64)
        id_rank[np.argsort(ids.to_numpy(dtype=object), kind="stable")] = np.arange(len(ids))
        pos = st["position"].to_numpy(dtype=np.int64, na_value=np.iinfo(np.int64).max)  # empty cells last
        order = keep[np.lexsort((pos[keep], id_rank[codes[keep]]))]
        steps = st.iloc[order].reset_index(drop=True)
        joined = ch[["name", "dance_type", "track_id"]].iloc[at[order]].reset_index(drop=True)
        return ch, pd.concat([steps, joined], axis=1)

    @cached_property
    def dance_groups(self) -> tuple[np.ndarray, np.ndarray]:
        """For the current steps (sorted, so each dance is one run of rows): the first row of
        each dance (n_dances,) and each row's dance number (n_steps,)."""
        _, steps = self.current
        codes, _ = pd.factorize(steps["choreography_id"])
        if not len(codes):
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        new_dance = np.r_[True, codes[1:] != codes[:-1]]
        return np.flatnonzero(new_dance), np.cumsum(new_dance) - 1

    @cached_property
    def step_caus(self) -> tuple[np.ndarray, pd.Index]:
        """The current steps' CAU names encoded once: codes (n_steps,), -1 for an empty cell, and the names."""
        codes, names = pd.factorize(self.current[1]["cau"])
        return codes, pd.Index(names)

    def map_step_cau(self, values: pd.Series) -> pd.Series:
        """``steps["cau"].map(values)`` through the codes: a lookup per distinct CAU, not per step."""
        codes, names = self.step_caus
        per_name = pd.Series(names, dtype=object).map(values)
        out = per_name.take(np.where(codes >= 0, codes, 0)).reset_index(drop=True)
        return out.where(codes >= 0) if (codes < 0).any() else out

    @cached_property
    def first_clip(self) -> pd.DataFrame:
        """One clip per CAU: the first (by release row, then id) that states its beats."""
        cl = self["clips"]
        cl = cl.assign(_o=cl["release_row"].fillna(10**9), _nb=cl["n_beats"].isna()).sort_values(
            ["_nb", "_o", "clip_id"]
        )
        return cl.drop_duplicates("cau").set_index("cau")

    @cached_property
    def budget(self) -> pd.Series:
        """Beat budget of each current dance, by choreography_id."""
        return self.current[1].groupby("choreography_id")["n_beats"].sum()

    @cached_property
    def type_tempo(self) -> tuple[pd.Series, dict[str, float]]:
        """Implied tempo of each current dance [bpm] and the median per dance type."""
        ch, _ = self.current
        span = (ch.set_index("choreography_id")["end_s"] - ch.set_index("choreography_id")["start_s"]).astype("Float64")
        bpm = (60.0 * self.budget.reindex(span.index) / span.where(span > 0)).astype("Float64")
        by_type = ch.set_index("choreography_id")["dance_type"]
        medians: dict[str, float] = {}
        for dt, vals in bpm.groupby(by_type):  # a handful of dance types
            vals = vals.dropna()
            if len(vals) >= MIN_DANCES_FOR_TEMPO:
                medians[str(dt)] = float(vals.median())
        return bpm, medians


def _step_key(name: str, position: int, cau: str) -> str:
    return f"{name} step {position} ({cau})"


def _tempo_verdict(ratio: float) -> str:
    for lo, hi in OCTAVE_BANDS:
        if lo <= ratio <= hi:
            return "tempo octave suspected: " + (
                "beats counted at twice the tempo" if ratio > 1 else "beats counted at half the tempo"
            )
    return "tempo far from the type's"


def _dup_sequences(steps: pd.DataFrame, tables: _Tables) -> list[tuple[str, pd.Index]]:
    """The CAU sequences (as text) that several current dances share, with their choreography
    ids, ordered by the text. Dances are bucketed by length and two polynomial hashes of their CAU
    codes (numpy, wrapping uint64); only dances sharing a bucket have their sequences compared."""
    starts, dance = tables.dance_groups
    codes, _ = tables.step_caus
    lengths = np.diff(np.r_[starts, len(steps)])
    pos = np.arange(len(steps)) - starts[dance]
    sym = (codes + 2).astype(np.uint64)  # an empty cell is a symbol too
    hashes = []
    for base in (np.uint64(1_000_003), np.uint64(0x9E3779B97F4A7C15)):
        powers = np.cumprod(np.r_[np.uint64(1), np.full(int(lengths.max()) - 1, base, np.uint64)])
        hashes.append(np.add.reduceat(sym * powers[pos], starts))
    buckets = pd.DataFrame({"n": lengths, "h1": hashes[0], "h2": hashes[1]})
    maybe = buckets.duplicated(keep=False).to_numpy()
    if not maybe.any():
        return []
    rows = np.isin(dance, np.flatnonzero(maybe))
    seq = steps.loc[rows].groupby("choreography_id", sort=False)["cau"].agg(" ".join)
    return [(text, ids) for text, ids in seq.groupby(seq).groups.items() if len(ids) > 1]


def _revisions_with_steps(tables: _Tables) -> pd.MultiIndex:
    """The distinct (choreography_id, revision) pairs of the steps, in the order they first occur."""
    st = tables["steps"]
    codes, ids = tables.step_dances
    rev = st["revision"]
    if st.empty or (codes < 0).any() or rev.isna().any():  # no steps, or empty key cells: let pandas handle them
        return pd.MultiIndex.from_frame(st[["choreography_id", "revision"]].drop_duplicates())
    r = rev.to_numpy(dtype=np.int64)
    radix = int(r.max()) - int(r.min()) + 1
    pairs = pd.unique(codes.astype(np.int64) * radix + (r - r.min()))
    return pd.MultiIndex.from_arrays(
        [ids.take(pairs // radix), pd.array(pairs % radix + r.min(), dtype=rev.dtype)],
        names=["choreography_id", "revision"],
    )


# -- stages ------------------------------------------------------------------------


def _check_keys(tables: _Tables, out: _Collector) -> None:
    for name, df in tables.items():
        pk = list(PRIMARY_KEYS[name])
        dup = df.duplicated(pk, keep=False).to_numpy()
        if dup.any():
            rows = np.flatnonzero(dup)
            counts = df.iloc[rows].groupby(pk, dropna=False).size()
            for key, n in counts.items():
                k = "/".join(str(x) for x in (key if isinstance(key, tuple) else (key,)))
                out.add(
                    "key.duplicate",
                    name,
                    k,
                    f"{n} rows share the key {dict(zip(pk, key if isinstance(key, tuple) else (key,)))}",
                    "give each row its own key or delete the copies",
                )

    cl = tables["clips"]
    for cau, g in cl[cl.duplicated("cau", keep=False)].groupby("cau"):
        desc = ", ".join(f"{r.clip_id}: {'no' if pd.isna(r.n_beats) else int(r.n_beats)} beats" for r in g.itertuples())
        beats = set(g["n_beats"].dropna().astype(int))
        if len(beats) > 1 or g["n_beats"].isna().any() or g["release_row"].notna().all():
            out.add(
                "dup.cau_clips",
                "clips",
                str(cau),
                f"CAU {cau} has {len(g)} clips ({desc}); the release keys clips by CAU name, so a lookup by name gets "
                "one of them arbitrarily",
                "keep one clip per CAU, or give the copies the same beats and mark which is preferred",
            )
    rng = cl[cl.duplicated(["c3d_id", "start_frame", "end_frame"], keep=False)]
    for (c3d, s, e), g in rng.groupby(["c3d_id", "start_frame", "end_frame"]):
        out.add(
            "dup.clip_range",
            "clips",
            ",".join(g["clip_id"]),
            f"clips {list(g['clip_id'])} all cover frames [{s}, {e}) of {c3d}",
            "delete the copies or fix their frame ranges",
        )

    ch, steps = tables.current
    if len(steps):
        names = ch.set_index("choreography_id")["name"]
        for text, ids in _dup_sequences(steps, tables):
            ns = sorted(names.reindex(ids).astype(str))
            out.add(
                "dup.dance_sequence",
                "choreographies",
                ns[0],
                f"dances {ns} have the same sequence of {len(text.split())} CAUs",
                "check whether one dance was copied from the other",
            )
    same = ch[ch.duplicated(["track_id", "annotator"], keep=False)]
    for (tr, who), g in same.groupby(["track_id", "annotator"]):
        out.add(
            "dup.dance_same_track",
            "choreographies",
            ",".join(sorted(g["name"].astype(str))),
            f"annotator {who!r} has {len(g)} dances of track {tr}: {sorted(g['name'].astype(str))}",
            "keep one, or record them under different annotators",
        )


def _check_dance_types(tables: _Tables, declared: tuple[DanceType, ...], out: _Collector) -> None:
    """Every dance type code in the tables is the release's or one the manifest declares."""
    known = known_dance_types(declared)
    fix = (
        "declare it with 'choreo dance-type add DS CODE --name NAME --beats-per-bar N --tempo MIN:MAX', "
        f"or use one of {list(known)}"
    )
    ch, _ = tables.current
    for table, df, key in (
        ("tracks", tables["tracks"], "track_id"),
        ("caus", tables["caus"], "cau"),
        ("choreographies", ch, "name"),
    ):
        codes = df["dance_type"]
        for r in df[codes.notna().to_numpy() & ~codes.isin(list(known)).to_numpy(dtype=bool)].itertuples():
            out.add(
                "ref.dance_type_unknown",
                table,
                getattr(r, key),
                f"dance type {r.dance_type!r} is neither the release's nor declared in the manifest (known: "
                f"{', '.join(known)})",
                fix,
            )


def _check_references(tables: _Tables, out: _Collector) -> None:
    tracks, caus, c3d, cl = tables["tracks"], tables["caus"], tables["c3d_files"], tables["clips"]
    allch = tables["choreographies"]
    ch, steps = tables.current
    track_type = tracks.drop_duplicates("track_id").set_index("track_id")["dance_type"]
    exists = (
        track_type.index.get_indexer(ch["track_id"]) >= 0
    )  # a hash lookup; isin on strings walks the index in Python
    their = ch["track_id"].map(track_type).astype("string")
    other = exists & (their != ch["dance_type"]).fillna(False).to_numpy(dtype=bool)
    flagged = ~exists | other
    for r, known_track in zip(ch[flagged].itertuples(), exists[flagged]):
        if not known_track:
            out.add(
                "ref.track",
                "choreographies",
                r.name,
                f"track {r.track_id!r} does not exist",
                "add the track or point the dance at an existing one",
            )
        else:
            out.add(
                "ref.dance_type",
                "choreographies",
                r.name,
                f"dance type is {r.dance_type!r} but track {r.track_id} is {track_type[r.track_id]!r}",
                "fix the dance type of the dance or of the track",
            )
    have = _revisions_with_steps(tables)
    revs = pd.MultiIndex.from_frame(allch[["choreography_id", "revision"]])
    for cid, rev in revs.difference(have):
        out.add(
            "ref.no_steps",
            "choreographies",
            f"{cid} rev {rev}",
            f"revision {rev} of {cid} has no steps",
            "save the revision again with its steps",
        )
    orphan = have.difference(revs)
    for cid, rev in orphan:
        out.add(
            "ref.steps_orphan",
            "steps",
            f"{cid} rev {rev}",
            f"steps of {cid} revision {rev}, which does not exist in choreographies",
            "delete those steps or restore the revision",
        )

    lib = caus.drop_duplicates("cau").set_index("cau")
    if len(steps):
        codes, names = tables.step_caus
        known = np.asarray(names.isin(lib.index), dtype=bool)[codes] & (codes >= 0)
        for r in steps[~known].itertuples():
            out.add(
                "ref.cau",
                "steps",
                _step_key(r.name, r.position, r.cau),
                f"CAU {r.cau!r} is not in the CAU library",
                "add it to the library or fix the name",
            )
        ctype = tables.map_step_cau(lib["dance_type"]).astype("string")
        wrong = known & ctype.notna().to_numpy() & (ctype != steps["dance_type"]).fillna(False).to_numpy()
        for r, t in zip(steps[wrong].itertuples(), ctype[wrong]):
            out.add(
                "ref.cau_type",
                "steps",
                _step_key(r.name, r.position, r.cau),
                f"CAU {r.cau} belongs to dance type {t!r}, the dance is {r.dance_type!r}",
                f"replace it with a {r.dance_type} CAU",
            )
    for r in cl[~cl["cau"].isin(lib.index)].itertuples():
        out.add(
            "ref.clip_cau",
            "clips",
            r.clip_id,
            f"clip names CAU {r.cau!r}, which is not in the library",
            "add the CAU or fix the clip",
        )
    files = c3d.drop_duplicates("c3d_id").set_index("c3d_id")
    for r in cl[~cl["c3d_id"].isin(files.index)].itertuples():
        out.add(
            "ref.clip_c3d",
            "clips",
            r.clip_id,
            f"clip names C3D file {r.c3d_id!r}, which is not in c3d_files",
            "add the file with 'choreo mocap add' or fix the clip",
        )
    for tid in sorted(set(tables["beats"]["track_id"]) - set(tracks["track_id"])):
        out.add(
            "ref.beats_track",
            "beats",
            str(tid),
            f"a beat grid belongs to track {tid!r}, which does not exist",
            "delete the grid or add the track",
        )

    # Clips inside their files.
    joined = cl.join(files[["n_frames", "frame_rate_hz"]].rename(columns={"frame_rate_hz": "file_fps"}), on="c3d_id")
    for r in joined.itertuples():
        if r.end_frame <= r.start_frame:
            out.add(
                "clip.range",
                "clips",
                r.clip_id,
                f"frame range [{r.start_frame:g}, {r.end_frame:g}) is empty or reversed",
                "set end_frame after start_frame",
            )
        elif not pd.isna(r.n_frames) and r.end_frame > r.n_frames:
            out.add(
                "clip.range",
                "clips",
                r.clip_id,
                f"frame range [{r.start_frame:g}, {r.end_frame:g}) ends after the {int(r.n_frames)} frames of "
                f"{r.c3d_id}.c3d",
                "fix the range against the file",
            )
        if not pd.isna(r.file_fps) and abs(r.frame_rate_hz - r.file_fps) > 1e-6:
            out.add(
                "clip.frame_rate",
                "clips",
                r.clip_id,
                f"clip counts frames at {r.frame_rate_hz:g} Hz, its file {r.c3d_id} is {r.file_fps:g} Hz",
                "use the file's frame rate",
            )
        if not pd.isna(r.release_half_start_frame):
            hs, he = r.start_frame / 2 + 1, r.end_frame / 2
            if abs(r.release_half_start_frame - hs) > 1e-6 or abs(r.release_half_end_frame - he) > 1e-6:
                out.add(
                    "clip.half_rate",
                    "clips",
                    r.clip_id,
                    f"half-rate frames [{r.release_half_start_frame:g}, {r.release_half_end_frame:g}] do not match "
                    f"[{r.start_frame:g}, {r.end_frame:g}) (expected [{hs:g}, {he:g}])",
                    "check which of the two ranges is right",
                )
    kinds = lib["kind"]
    for r in cl[cl["cau"].map(kinds).isin(["special", "no_motion"]).to_numpy()].itertuples():
        out.add(
            "clip.special",
            "clips",
            r.clip_id,
            f"{r.cau} is a {kinds[r.cau]} token but has a clip of {r.end_frame - r.start_frame:g} frames ({r.n_beats} "
            f"beats) in {r.c3d_id}",
            "delete the clip, or rename it to the CAU it shows",
        )
    for c3d_id, g in cl.sort_values(["c3d_id", "start_frame"]).groupby("c3d_id"):
        ends = g["end_frame"].cummax().shift()
        for r, prev_end in zip(g.itertuples(), ends):
            if not pd.isna(prev_end) and r.start_frame < prev_end:
                out.add(
                    "clip.overlap",
                    "clips",
                    r.clip_id,
                    f"starts at frame {r.start_frame:g}, before an earlier clip of {c3d_id} ends at {prev_end:g} "
                    f"({prev_end - r.start_frame:g} frames shared)",
                    "move the boundary so the clips only touch",
                )


def _check_time(tables: _Tables, out: _Collector) -> None:
    ch, steps = tables.current
    if len(steps):
        starts, dance = tables.dance_groups
        rank = np.arange(len(steps)) - starts[dance]  # the step's place in its dance
        pos_ok = rank == steps["position"].to_numpy(dtype=np.int64, na_value=-1)
        for name in steps.loc[~pos_ok].drop_duplicates("choreography_id")["name"]:
            out.add(
                "time.position",
                "steps",
                str(name),
                "step positions are not 0, 1, 2, ... in order",
                "renumber the steps",
            )
        nb = steps["n_beats"].to_numpy(dtype=np.int64, na_value=0)
        ends = np.cumsum(nb)
        expected = ends - (ends - nb)[starts][dance] - nb  # beats of the earlier steps of the same dance
        first = rank == 0
        sb = steps["start_beat"].to_numpy(dtype=np.int64, na_value=-1)
        for i in np.flatnonzero(sb != expected):
            r = steps.iloc[i]
            key = _step_key(r["name"], int(r["position"]), r["cau"])
            if first[i]:
                out.add(
                    "time.first_beat",
                    "steps",
                    key,
                    f"the first step starts at dance beat {r['start_beat']}, expected 0",
                    "start the dance at beat 0 and move the dance's start_s instead",
                )
            elif sb[i] > expected[i]:
                out.add(
                    "time.gap",
                    "steps",
                    key,
                    f"starts at beat {r['start_beat']}, but the previous step ends at beat {expected[i]}: "
                    f"{sb[i] - expected[i]} beats uncovered",
                    f"insert {sb[i] - expected[i]} NIL steps or move the step",
                )
            else:
                out.add(
                    "time.overlap",
                    "steps",
                    key,
                    f"starts at beat {r['start_beat']}, but the previous step ends at beat {expected[i]}: "
                    f"{expected[i] - sb[i]} beats overlap",
                    "shorten the previous step or move this one",
                )
        codes, names = tables.step_caus
        nil_code = names.get_indexer(["NIL"])[0]
        nil = (codes == nil_code) & (nil_code >= 0) & (steps["n_beats"].to_numpy(dtype=np.int64, na_value=1) != 1)
        for r in steps[nil].itertuples():
            out.add(
                "time.nil_beats",
                "steps",
                _step_key(r.name, r.position, r.cau),
                f"NIL lasts {r.n_beats} beats; NIL means 'wait one beat'",
                f"replace it with {r.n_beats} NIL steps of 1 beat",
            )

    tracks = tables["tracks"].drop_duplicates("track_id").set_index("track_id")
    known = tracks["duration_s"].dropna()
    for tid, d in known[known < MIN_AUDIO_S].items():
        out.add(
            "file.audio_short",
            "tracks",
            str(tid),
            f"audio lasts {d:.2f} s, shorter than the {MIN_AUDIO_S:.0f} s music window",
            "use a longer recording",
        )
    dur = ch["track_id"].map(tracks["duration_s"]).astype("Float64").to_numpy(dtype=float, na_value=np.nan)
    start = ch["start_s"].to_numpy(dtype=float, na_value=np.nan)
    end = ch["end_s"].to_numpy(dtype=float, na_value=np.nan)
    for r in ch[end <= start].itertuples():  # NaN compares False: no end, no finding
        out.add(
            "time.span",
            "choreographies",
            r.name,
            f"ends at {r.end_s:.2f} s, not after its start at {r.start_s:.2f} s",
            "fix start_s or end_s",
        )
    starts_after = start >= dur
    ends_after = ~starts_after & (end > dur + END_TOLERANCE_S)
    for r, d, late_start in zip(
        ch[starts_after | ends_after].itertuples(),
        dur[starts_after | ends_after],
        starts_after[starts_after | ends_after],
    ):
        if late_start:
            out.add(
                "time.beyond_audio",
                "choreographies",
                r.name,
                f"starts at {r.start_s:.2f} s but the audio of {r.track_id} ends at {d:.2f} s",
                "fix the start or the track's audio",
            )
        else:
            out.add(
                "time.beyond_audio",
                "choreographies",
                r.name,
                f"ends at {r.end_s:.2f} s but the audio of {r.track_id} decodes to {d:.2f} s ({r.end_s - d:.2f} s "
                "beyond)",
                "replace the audio with the complete file, or shorten the dance",
            )

    bpm, medians = tables.type_tempo
    b = bpm.reindex(ch["choreography_id"]).to_numpy(dtype=float, na_value=np.nan)
    med = ch["dance_type"].map(medians).to_numpy(dtype=float, na_value=np.nan)
    ratio = b / med
    off = (ratio > TEMPO_TOLERANCE) | (ratio < 1 / TEMPO_TOLERANCE)
    budget = tables.budget
    for r, bv, mv, q in zip(ch[off].itertuples(), b[off], med[off], ratio[off]):
        n = int(budget[r.choreography_id])
        out.add(
            "time.tempo",
            "choreographies",
            r.name,
            f"{n} beats in {r.end_s - r.start_s:.1f} s imply {bv:.1f} bpm, {q:.2f}x the {mv:.1f} bpm median of dance "
            f"type {r.dance_type}; {_tempo_verdict(q)}",
            "recount the beats of each step, or check start_s and end_s",
        )

    beats = tables["beats"]
    if len(beats):
        grids = beats.sort_values(["track_id", "grid", "beat_index"])
        for (tid, grid), gg in grids.groupby(["track_id", "grid"]):
            idx, tm = gg["beat_index"].to_numpy(), gg["time_s"].to_numpy(dtype=float)
            if not (np.array_equal(idx, np.arange(len(idx))) and np.all(np.diff(tm) > 0)):
                out.add(
                    "time.grid_order",
                    "beats",
                    f"{tid}/{grid}",
                    f"beat indices run {idx[:3].tolist()}... over {len(idx)} beats; times must increase strictly and "
                    f"indices be 0..{len(idx) - 1}",
                    "renumber the grid or delete duplicate beats",
                )
            d = tracks["duration_s"].get(tid)
            if d is not None and not pd.isna(d) and tm.size and tm[-1] > d + END_TOLERANCE_S:
                out.add(
                    "time.grid_beyond_audio",
                    "beats",
                    f"{tid}/{grid}",
                    f"last beat at {tm[-1]:.2f} s, the audio ends at {d:.2f} s",
                    "delete the beats after the end",
                )
        _check_grid_budget(ch, tables.budget, grids, out)


def _check_grid_budget(ch: pd.DataFrame, budget: pd.Series, grids: pd.DataFrame, out: _Collector) -> None:
    """Once a grid exists: place each dance on it (choreo.dataset.music.align) and report a poor fit."""
    from choreo.dataset.music.align import align_dance
    from choreo.dataset.music.placement import applicable_grid_rows

    chosen = {}
    for tid, gg in grids.groupby("track_id"):
        found = applicable_grid_rows(gg)
        if found is not None:
            chosen[tid] = (found[0], found[1]["time_s"].to_numpy(dtype=float))
    for r in ch.itertuples():
        if r.track_id not in chosen or r.choreography_id not in budget.index:
            continue
        grid, tm = chosen[r.track_id]
        if tm.size < 2:
            continue
        end_s = None if pd.isna(r.end_s) else float(r.end_s)
        a = align_dance(float(r.start_s), end_s, int(budget[r.choreography_id]), tm)
        _report_start(r, a, grid, tm, out)
        if a.budget_fits is False:
            verdict = f"; {_tempo_verdict(a.budget_ratio)}" if a.grid_beats_in_span else ""
            out.add(
                "time.grid_budget",
                "choreographies",
                r.name,
                f"the steps need {a.need_beats} beats but the {grid} grid has {a.grid_beats_in_span} beats in "
                f"[{r.start_s:.2f}, {end_s:.2f}) s ({a.budget_ratio:.2f}x){verdict}",
                "correct the grid (halve/double/shift) or the steps' beats",
            )
        if a.beats_beyond_grid > 0:
            out.add(
                "align.beyond_grid",
                "choreographies",
                r.name,
                f"placed beat by beat from {grid} beat {a.nearest_beat}, the {a.need_beats} beats of the steps end at "
                f"grid beat {a.placed_end_beat}, {a.beats_beyond_grid} beats past the grid's last beat "
                f"({a.grid_length} beats, last at {tm[-1]:.2f} s)",
                "shorten the dance, or check the grid and the audio's end",
            )


def _report_start(r, a: "Alignment", grid: str, tm: np.ndarray, out: _Collector) -> None:
    """The start's place on the grid; which cases are information and which a warning is
    decided in choreo.dataset.music.align (measured on the release: its start times are not beat-precise)."""
    fit = a.start_fit
    if fit == "on_beat":
        return
    beat_s = tm[a.nearest_beat]
    if fit == "between_beats":
        out.add(
            "align.start_offset",
            "choreographies",
            r.name,
            f"starts at {r.start_s:.2f} s, {a.start_offset_s:+.3f} s ({a.start_offset_beats:+.2f} beats) from the "
            f"nearest {grid} beat {a.nearest_beat} at {beat_s:.2f} s, where it is placed",
            "nothing to do; for a beat-precise start, move it onto the beat",
        )
        return
    where = "before the first" if a.start_offset_s < 0 else "after the last"
    lead = (
        f"starts at {r.start_s:.2f} s, {a.beats_outside_grid:.2f} beats ({abs(a.start_offset_s):.2f} s) {where} "
        f"{grid} beat (beat {a.nearest_beat}, at {beat_s:.2f} s)"
    )
    if a.end_s is not None:
        fit_text = (
            f"the {a.need_beats} beats of its steps against {a.grid_beats_in_span} grid beats up to its end "
            f"at {a.end_s:.2f} s"
        )
    else:
        fit_text = (
            f"the {a.need_beats} beats of its steps placed from there end at grid beat {a.placed_end_beat} "
            f"of {a.grid_length}"
        )
    if fit == "outside_fits":
        out.add(
            "align.start_offset",
            "choreographies",
            r.name,
            f"{lead}; it fits the grid from that beat ({fit_text}), so it is placed there",
            "nothing to do; or move the start onto that beat",
        )
    else:
        out.add(
            "align.start_off_grid",
            "choreographies",
            r.name,
            f"{lead}, and does not fit the grid from there ({fit_text}): its first beat cannot be placed",
            "check the start time, the steps' beats and the grid (see time.grid_budget)",
        )


def _check_agreement(tables: _Tables, out: _Collector) -> None:
    ch, steps = tables.current
    clip = tables.first_clip
    lib = tables["caus"].drop_duplicates("cau").set_index("cau")
    if len(steps):
        cb = tables.map_step_cau(clip["n_beats"]).astype("Float64")
        differ = (cb.notna() & (cb != steps["n_beats"].astype("Float64"))).to_numpy(dtype=bool)
        sub = steps[differ].assign(_cb=cb[differ])
        for (cau, nb, cbv), g in sub.groupby(["cau", "n_beats", "_cb"]):
            names = sorted(set(g["name"].astype(str)))
            where = ", ".join(f"{r.name} step {r.position}" for r in g.head(5).itertuples()) + (
                f" and {len(g) - 5} more" if len(g) > 5 else ""
            )
            out.add(
                "agree.step_beats",
                "steps",
                f"{names[0]} step {int(g['position'].iloc[0])} ({cau})",
                f"{cau} lasts {nb} beats in {len(g)} steps ({where}) but its clip {clip.loc[cau, 'clip_id']} lasts "
                f"{int(cbv)} beats",
                "fix the step's beats or the clip's",
            )
    both = lib.join(clip[["n_beats", "clip_id"]].rename(columns={"n_beats": "clip_beats"}), how="inner")
    for cau, r in both.iterrows():
        if not pd.isna(r["n_beats"]) and not pd.isna(r["clip_beats"]) and r["n_beats"] != r["clip_beats"]:
            out.add(
                "agree.library_beats",
                "caus",
                str(cau),
                f"the library says {int(r['n_beats'])} beats, clip {r['clip_id']} {int(r['clip_beats'])}",
                "make the library's beats agree with the clip",
            )
    _, medians = tables.type_tempo
    cl = tables["clips"]
    ctype = cl["cau"].map(lib["dance_type"])
    for r, dt in zip(cl.itertuples(), ctype):
        if pd.isna(dt) or dt not in medians or pd.isna(r.n_beats) or r.end_frame <= r.start_frame:
            continue
        bpm = implied_tempo_bpm(r.n_beats, (r.end_frame - r.start_frame) / r.frame_rate_hz)
        ratio = bpm / medians[dt]
        if ratio > TEMPO_TOLERANCE or ratio < 1 / TEMPO_TOLERANCE:
            out.add(
                "agree.clip_tempo",
                "clips",
                r.clip_id,
                f"{r.n_beats} beats in {r.end_frame - r.start_frame:g} frames at {r.frame_rate_hz:g} Hz imply "
                f"{bpm:.1f} bpm, {ratio:.2f}x the {medians[dt]:.1f} bpm median of dance type {dt}; "
                f"{_tempo_verdict(ratio)}",
                "check the clip's beats and frame range",
            )
    for r in cl[cl["n_beats"].isna()].itertuples():
        out.add(
            "empty.cell",
            "clips",
            r.clip_id,
            f"clip of {r.cau} in {r.c3d_id} has no beat count",
            "fill in the beats the clip lasts",
        )


def _check_coverage(tables: _Tables, out: _Collector) -> None:
    _, steps = tables.current
    lib = tables["caus"].drop_duplicates("cau").set_index("cau")
    files = tables["c3d_files"].drop_duplicates("c3d_id").set_index("c3d_id")
    cl = tables["clips"]
    usable_file = (
        cl["c3d_id"].map(files["sha256"]).notna() & cl["n_beats"].notna() & (cl["end_frame"] > cl["start_frame"])
    )
    usable = set(cl.loc[usable_file.to_numpy(dtype=bool), "cau"])
    codes, names = tables.step_caus
    starts, dance = tables.dance_groups
    dance_names = pd.factorize(steps["name"].iloc[starts])[0][dance]  # a dance's name is on each of its steps
    n = np.bincount(codes[codes >= 0], minlength=len(names))
    both = (codes >= 0) & (dance_names >= 0)
    radix = int(dance_names.max(initial=0)) + 1
    pairs = pd.unique(codes[both].astype(np.int64) * radix + dance_names[both])  # distinct (CAU, dance name)
    dances = np.bincount(pairs // radix, minlength=len(names))
    uses = pd.DataFrame({"n": n, "dances": dances}, index=names).sort_index()  # as steps.groupby("cau"): by name
    uses = uses[uses["n"] > 0]
    for cau, u in uses.iterrows():
        if cau not in lib.index:
            continue
        kind = lib.loc[cau, "kind"]
        if kind == "no_motion":
            out.add(
                "coverage.declared_no_motion",
                "caus",
                str(cau),
                f"{cau} is used {u['n']} times in {u['dances']} dances and is declared to have no motion",
                "nothing to do; motion models hold the previous pose",
            )
        elif kind == "motion" and cau not in usable:
            have = cl[cl["cau"] == cau]
            why = (
                "no clip"
                if have.empty
                else "clips whose C3D files are absent: " + ", ".join(f"{r.clip_id}" for r in have.itertuples())
            )
            out.add(
                "coverage.no_motion",
                "caus",
                str(cau),
                f"{cau} is used {u['n']} times in {u['dances']} dances but has {why}",
                "add the C3D file or record a clip",
            )
    used = set(uses.index)
    for cau in lib.index:
        if lib.loc[cau, "kind"] == "motion" and cau not in used:
            out.add(
                "coverage.unused",
                "caus",
                str(cau),
                f"{cau} is in the library but no current dance uses it",
                "nothing to do, or remove it from the library",
            )


def _check_files(
    ds: Dataset, tables: dict[str, pd.DataFrame], out: _Collector, decode_audio: bool, workers: int
) -> None:
    ch = latest(tables["choreographies"])
    jobs: list[tuple[str, str, Any]] = []  # (table, key, its row from itertuples)
    for r in tables["tracks"].itertuples():
        jobs.append(("tracks", r.track_id, r))
    for r in tables["c3d_files"].itertuples():
        jobs.append(("c3d_files", r.c3d_id, r))
    used_by = ch.groupby("track_id")["name"].agg(lambda s: ", ".join(sorted(s.astype(str))))

    def check(job: tuple[str, str, Any]) -> list[tuple]:
        table, key, r = job
        found: list[tuple] = []
        rel = r.path
        if rel is None or pd.isna(rel):
            what = f"used by {used_by.get(key, 'no dance')}" if table == "tracks" else "C3D file"
            found.append(
                (
                    "file.missing",
                    table,
                    key,
                    f"the file was absent at import and has no stored copy ({what})",
                    "add the file to the dataset and re-run the import",
                )
            )
            return found
        try:
            path = ds.resolve(rel)
        except DatasetError as exc:
            found.append(
                ("file.path", table, key, str(exc), "store the file inside the dataset and use a relative path")
            )
            return found
        if not os.path.lexists(path):
            used = f" (used by {used_by[key]})" if table == "tracks" and key in used_by.index else ""
            if isinstance(r.sha256, str):  # it was stored: someone deleted it
                found.append(
                    (
                        "file.deleted",
                        table,
                        key,
                        f"{rel} was stored but is gone from disk{used}",
                        "restore the file from a copy, or add it again ('choreo track-add', 'choreo mocap add')",
                    )
                )
            else:
                found.append(
                    (
                        "file.missing",
                        table,
                        key,
                        f"{rel} is absent{used}",
                        "add the file to the dataset and re-run the import",
                    )
                )
            return found
        if not path.is_file():  # a FIFO would block the reads below
            kind = "a directory" if path.is_dir() else "a FIFO" if path.is_fifo() else "not a regular file"
            found.append(
                (
                    "file.not_regular",
                    table,
                    key,
                    f"{rel} is {kind}, not the stored file",
                    "remove it and restore the file",
                )
            )
            return found
        if isinstance(r.sha256, str):
            try:
                digest = sha256_file(path)
            except DatasetError as exc:
                found.append(("file.not_regular", table, key, str(exc), "remove it and restore the file"))
                return found
            if digest != r.sha256:
                found.append(
                    (
                        "file.checksum",
                        table,
                        key,
                        f"{rel} has SHA-256 {digest[:12]}..., the table records {r.sha256[:12]}...",
                        "restore the original file, or re-import it to record the new one",
                    )
                )
        if table == "c3d_files" and decode_audio:
            found += _check_c3d(path, rel, key, r)
        if table == "tracks" and decode_audio:
            try:
                info = probe_audio(path, decode=True)
            except MediaError as exc:
                found.append(
                    ("file.audio_unreadable", table, key, str(exc), "replace the file with audio that decodes")
                )
                return found
            for note in info.notes:  # the decoder's: the one it gives is about the Xing header's stream size
                found.append(
                    (
                        "file.audio_stream_size",
                        table,
                        key,
                        f"{rel}: {note.removeprefix(f'{path}: ')}",
                        "replace the file with a complete copy, or re-encode it so that its header is written anew",
                    )
                )
            if not pd.isna(r.duration_s) and abs(info.duration_s - r.duration_s) > AUDIO_LENGTH_TOLERANCE_S:
                found.append(
                    (
                        "file.audio_length",
                        table,
                        key,
                        f"{rel} decodes to {info.duration_s:.2f} s, the table says {r.duration_s:.2f} s",
                        "re-import the track so its duration is measured again",
                    )
                )
            if abs(info.header_duration_s - info.duration_s) > TRUNCATION_TOLERANCE_S:
                found.append(
                    (
                        "file.audio_truncated",
                        table,
                        key,
                        f"{rel}: the header claims {info.header_duration_s:.2f} s but only {info.duration_s:.2f} s "
                        f"decode ({info.header_duration_s - info.duration_s:.2f} s lost)",
                        "replace the file with a complete copy",
                    )
                )
        return found

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        for found in pool.map(check, jobs):
            for f in found:
                out.add(*f)


def _check_c3d(path, rel: str, key: str, r) -> list[tuple]:
    """Re-read a stored C3D file with the toolkit's one reader, as audio is re-decoded."""
    from choreo.dataset.mocap.io import MocapError, read_c3d

    try:
        d = read_c3d(path)
    except MocapError as exc:
        return [
            (
                "file.c3d_unreadable",
                "c3d_files",
                key,
                f"{rel}: {str(exc).split(': ', 1)[-1]}",
                "restore the file from a copy, or add it again with 'choreo mocap add'",
            )
        ]
    diffs = [
        f"{what} {got} (the table says {want})"
        for what, got, want in (
            ("frames", d.n_frames, r.n_frames),
            ("markers", d.n_markers, r.n_markers),
            ("frame rate [Hz]", d.frame_rate_hz, r.frame_rate_hz),
        )
        if not pd.isna(want) and abs(float(got) - float(want)) > 1e-6
    ]
    if diffs:
        return [
            (
                "file.c3d_mismatch",
                "c3d_files",
                key,
                f"{rel} reads as " + ", ".join(diffs),
                "add the file again with 'choreo mocap add' so its facts are measured again",
            )
        ]
    return []


def summary_line(report: Report) -> str:
    return (
        f"{report.count('error')} errors, {report.count('warning')} warnings, {report.count('info')} infos "
        f"in {report.rows_checked} rows (dataset revision {report.dataset_revision}, {report.elapsed_s:.2f} s)"
    )


def codes_table() -> str:
    """The catalogue of finding codes as a Markdown table (for the docs)."""
    lines = ["| code | severity | meaning |", "|---|---|---|"]
    lines += [f"| `{c}` | {s} | {d} |" for c, (s, d) in CODES.items()]
    return "\n".join(lines)
