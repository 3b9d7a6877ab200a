"""The ChoreoNet release (Ye et al., ACM MM 2020): read it into a dataset and write it back.

Release layout (see ``../shared/choreonet/FORMAT.md``)::

    choreography/{C,R,T,W}.json   dances: name, dance_type, dance_id, start_pos, end_pos (25 fps), movements, durations
    movement_interval.csv         CAU -> C3D clip: c3d_file, movement_tag, fake_start_frame, fake_end_frame, start_frame, end_frame, beats
    music/<type>/<dance_id>.mp3
    raw_c3d/<name>.c3d

Import checks the whole source before it writes anything: malformed files stop
it with :class:`~dataset.store.DatasetError` (exit code 2) naming the file and
record. Absent music and C3D files are recorded (rows with null checksums and an
``import_report`` in the manifest) and do not stop it. Re-running it skips files
whose checksum is already known and dances whose content is unchanged; a dance
that changed in the source gets a new revision.

Export writes the release format back: same dances, movements, durations,
positions and CSV rows, in the release's byte format (``json.dumps`` arrays,
CRLF CSV).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jsonschema
import pandas as pd
from tqdm import tqdm

import schemas
from dataset.media import MediaError, probe_audio, probe_c3d
from dataset.records import DANCE_TYPES, NO_MOTION_TOKENS, SPECIAL_TOKENS, C3dFile, Cau, Choreography, Clip, Track
from dataset.choreography import latest, make_steps, StepSpec
from dataset.schema import frame_from_records
from dataset.store import Dataset, DatasetError, atomic_write_bytes, check_file_name, inside, open_regular, printable, utc_now
from dataset.timebase import RELEASE_MOCAP_FPS, music_frame_to_s, s_to_music_frame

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


def read_dances(path: Path, dance_type: str) -> list[ReleaseDance]:
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    if not isinstance(raw, list):
        raise DatasetError(f"{path}: expected a JSON array of dances, got {type(raw).__name__}")
    validator = jsonschema.Draft202012Validator(schemas.load("choreonet_dance"))
    out = []
    for i, rec in enumerate(raw):
        label = f"record {i}" + (f" ({rec.get('name')})" if isinstance(rec, dict) and isinstance(rec.get("name"), str) else "")
        errors = sorted(validator.iter_errors(rec), key=lambda e: list(e.absolute_path))
        if errors:
            e = errors[0]
            where = "/".join(str(p) for p in e.absolute_path) or "(record)"
            raise DatasetError(f"{path}: {label}: field '{where}': {e.message} (schemas/choreonet_dance.schema.json)")
        if rec["dance_type"] != dance_type:
            raise DatasetError(f"{path}: {label}: dance_type is '{rec['dance_type']}' but the file holds type '{dance_type}' dances")
        if len(rec["movements"]) != len(rec["durations"]):
            raise DatasetError(f"{path}: {label}: {len(rec['movements'])} movements but {len(rec['durations'])} durations; they must pair up")
        if rec["end_pos"] <= rec["start_pos"]:
            raise DatasetError(f"{path}: {label}: end_pos {rec['end_pos']} is not after start_pos {rec['start_pos']}")
        out.append(ReleaseDance(i, rec["name"], rec["dance_type"], rec["dance_id"], rec["start_pos"], rec["end_pos"], list(rec["movements"]), list(rec["durations"])))
    return out


def _number(path: Path, row: int, column: str, text: str, allow_empty: bool = False) -> float | None:
    if text.strip() == "":
        if allow_empty:
            return None
        raise DatasetError(f"{path}: row {row}: column '{column}' is empty")
    try:
        value = float(text)
    except ValueError:
        raise DatasetError(f"{path}: row {row}: column '{column}' is {text!r}, not a number") from None
    if not math.isfinite(value):
        raise DatasetError(f"{path}: row {row}: column '{column}' is {text!r}, not a finite number")
    return value


def read_intervals(path: Path) -> list[ReleaseClip]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise DatasetError(f"{path}: not valid CSV ({exc})") from None
    if not rows or rows[0] != CSV_COLUMNS:
        got = rows[0] if rows else []
        raise DatasetError(f"{path}: header is {got}, expected {CSV_COLUMNS}")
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
        if beats is not None and (beats < 1 or not float(beats).is_integer()):
            raise DatasetError(f"{path}: row {i} ({tag}): beats is {cells[6]!r}; it must be a whole number of at least 1")
        if s < 0 or e < 0:
            raise DatasetError(f"{path}: row {i} ({tag}): frame range [{cells[4]}, {cells[5]}) is negative")
        if e <= s:
            raise DatasetError(f"{path}: row {i} ({tag}): frame range [{cells[4]}, {cells[5]}) is empty or reversed; end_frame must be after start_frame")
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", c3d):
            raise DatasetError(f"{path}: row {i} ({tag}): c3d_file {c3d!r} is not a plain file name")
        out.append(ReleaseClip(i, c3d, tag, fs, fe, s, e, None if beats is None else int(beats)))
    return out


def read_release(src: Path) -> Release:
    """Parse and check the release's metadata; nothing is written."""
    if not src.is_dir():
        raise DatasetError(f"{src}: no such directory")
    missing: list[str] = []
    dances: list[ReleaseDance] = []
    for t in DANCE_TYPES:
        p = src / "choreography" / f"{t}.json"
        if p.exists():
            dances.extend(read_dances(p, t))
        else:
            missing.append(f"choreography/{t}.json")
    extra = sorted(p.name for p in (src / "choreography").glob("*.json") if p.stem not in DANCE_TYPES) if (src / "choreography").is_dir() else []
    if extra:
        raise DatasetError(f"{src / 'choreography'}: files {extra} name unknown dance types; known: {list(DANCE_TYPES)}")
    if not dances:
        raise DatasetError(f"{src}: no choreography/<type>.json files; is this the ChoreoNet release?")
    p = src / "movement_interval.csv"
    clips = read_intervals(p) if p.exists() else []
    if not p.exists():
        missing.append("movement_interval.csv")
    names = [d.name for d in dances]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise DatasetError(f"{src / 'choreography'}: dance names {dup} occur more than once; names are the dances' keys")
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

    def as_text(self) -> str:
        lines = [
            f"imported into {self.dataset}: {self.dances_added} dances added, {self.dances_revised} revised, {self.dances_unchanged} unchanged",
            f"files: {self.files_copied} copied/probed, {self.files_known} already known",
        ]
        if self.missing:
            lines.append(f"absent in the source ({len(self.missing)}), recorded and skipped: " + ", ".join(self.missing))
        return "\n".join(lines)


def _cau_record(name: str, beats: int | None) -> Cau:
    if name in SPECIAL_TOKENS:
        return Cau(name, None, "special", 1 if name == "NIL" else None, None, None)
    if name in NO_MOTION_TOKENS:
        return Cau(name, None, "no_motion", None, None, None)
    m = CAU_NAME.match(name)
    if m:
        return Cau(name, m.group(1), "motion", beats, int(m.group(2)), int(m.group(3)))
    return Cau(name, None, "motion", beats, None, None)


def _merge(old: pd.DataFrame, new: pd.DataFrame, key: str) -> pd.DataFrame:
    """Rows of ``new`` replace rows of ``old`` with the same key; other old rows stay."""
    kept = old[~old[key].isin(new[key])]
    return pd.concat([kept, new], ignore_index=True) if len(kept) else new


def import_release(
    src: Path, dst: Path, show_progress: bool = False, decode_audio: bool = True
) -> ImportSummary:
    """Import the release at ``src`` into the dataset ``dst`` (created if absent)."""
    src, dst = Path(src), Path(dst)
    release = read_release(src)  # fails before anything is written
    created = not (dst / "dataset.json").exists()
    if created and dst.exists() and any(dst.iterdir()):
        raise DatasetError(f"{dst}: exists, is not empty and holds no dataset; choose an empty or new directory")
    try:
        ds = Dataset.create(dst, message=f"import {src}") if created else Dataset.open(dst)
        with tqdm(desc="import files", unit="file", disable=not show_progress, leave=False) as bar:
            return _import_into(ds, src, release, bar, decode_audio)
    except BaseException:
        if created:
            shutil.rmtree(dst, ignore_errors=True)  # a failed first import leaves nothing behind
        raise


def _import_into(ds: Dataset, src: Path, release: Release, bar: tqdm, decode_audio: bool) -> ImportSummary:
    summary = ImportSummary(ds.root, missing=list(release.missing))
    wanted = sorted({(d.dance_type, d.dance_id) for d in release.dances}, key=lambda k: (k[0], k[1]))
    stems = {c.c3d_file for c in release.clips}
    if (src / "raw_c3d").is_dir():
        stems |= {p.stem for p in (src / "raw_c3d").glob("*.c3d")}
    bar.reset(total=len(wanted) + len(stems))
    known = ds.read_tables(["tracks", "c3d_files"])
    known_audio = {r.sha256: r for r in known["tracks"].itertuples() if isinstance(r.sha256, str)}
    known_c3d = {r.sha256: r for r in known["c3d_files"].itertuples() if isinstance(r.sha256, str)}

    # Tracks: one per (type, dance_id) the dances use.
    tracks: list[Track] = []
    for t, did in wanted:
        rel = f"music/{t}/{did}.mp3"
        bar.set_postfix_str(rel)
        bar.update()
        p = src / rel
        tid = f"{t}-{did}"
        title = f"{DANCE_TYPES[t]} {did}"
        if not p.exists():
            summary.missing.append(rel)
            tracks.append(Track(tid, t, title, rel, None, None, None, None, None, did))
            continue
        stored, digest = ds.store_file(p, "audio", p.suffix)
        prev = known_audio.get(digest)
        if prev is not None and not pd.isna(prev.duration_s):
            summary.files_known += 1
            tracks.append(Track(tid, t, title, stored, digest, float(prev.duration_s), float(prev.header_duration_s), int(prev.sample_rate_hz), int(prev.n_channels), did))
            continue
        try:
            info = probe_audio(p, decode=decode_audio)
        except MediaError as exc:
            raise DatasetError(str(exc)) from None
        summary.files_copied += 1
        tracks.append(Track(tid, t, title, stored, digest, info.duration_s, info.header_duration_s, info.sample_rate_hz, info.n_channels, did))

    # C3D files: those the clips name and any others in raw_c3d/.
    c3d_rows: list[C3dFile] = []
    rates: dict[str, float] = {}
    for stem in sorted(stems):
        p = src / "raw_c3d" / f"{stem}.c3d"
        bar.set_postfix_str(f"raw_c3d/{stem}.c3d")
        bar.update()
        if not p.exists():
            summary.missing.append(f"raw_c3d/{stem}.c3d")
            c3d_rows.append(C3dFile(stem, None, None, None, None, None, None, None))
            continue
        stored, digest = ds.store_file(p, "c3d", ".c3d")
        prev = known_c3d.get(digest)
        if prev is not None:
            summary.files_known += 1
            c3d_rows.append(C3dFile(stem, digest, stored, prev.frame_rate_hz, prev.n_frames, prev.first_frame, prev.n_markers, prev.units))
        else:
            try:
                info = probe_c3d(p)
            except MediaError as exc:
                raise DatasetError(str(exc)) from None
            summary.files_copied += 1
            c3d_rows.append(C3dFile(stem, digest, stored, info.frame_rate_hz, info.n_frames, info.first_frame, info.n_markers, info.units))
        rates[stem] = float(c3d_rows[-1].frame_rate_hz)

    # Clips, keyed '<CAU>@<c3d>' ('#2', '#3' for repeats in one file).
    clips: list[Clip] = []
    seen: dict[str, int] = {}
    for c in release.clips:
        base = f"{c.movement_tag}@{c.c3d_file}"
        seen[base] = seen.get(base, 0) + 1
        cid = base if seen[base] == 1 else f"{base}#{seen[base]}"
        clips.append(Clip(cid, c.movement_tag, c.c3d_file, c.start_frame, c.end_frame, rates.get(c.c3d_file, RELEASE_MOCAP_FPS), c.beats, c.row, c.fake_start_frame, c.fake_end_frame))

    # CAU library: every name the clips or dances use; beats from the first clip that states them.
    clip_beats: dict[str, int] = {}
    for c in release.clips:
        if c.beats is not None:
            clip_beats.setdefault(c.movement_tag, c.beats)
    names = list(dict.fromkeys([c.movement_tag for c in release.clips] + [m for d in release.dances for m in d.movements] + list(SPECIAL_TOKENS)))
    caus = [_cau_record(n, clip_beats.get(n)) for n in names]
    # CAUs without a clip take the beats their dances give them, when those agree.
    dance_beats: dict[str, set[int]] = {}
    for d in release.dances:
        for m, b in zip(d.movements, d.durations):
            dance_beats.setdefault(m, set()).add(b)
    caus = [c if c.n_beats is not None or c.kind != "motion" or len(dance_beats.get(c.cau, ())) != 1 else Cau(c.cau, c.dance_type, c.kind, next(iter(dance_beats[c.cau])), c.figure, c.variant) for c in caus]

    with ds.transaction(f"import-choreonet {src}") as txn:
        txn.write("tracks", _merge(txn.read("tracks"), frame_from_records("tracks", tracks), "track_id"))
        txn.write("c3d_files", _merge(txn.read("c3d_files"), frame_from_records("c3d_files", c3d_rows), "c3d_id"))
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
            new_ch.append(Choreography(d.name, rev, d.name, f"{d.dance_type}-{d.dance_id}", d.dance_type, RELEASE_ANNOTATOR, "approved", start_s, end_s, None, now, "imported from the ChoreoNet release" if rev == 1 else "re-imported: the release changed", d.order))
            new_st.extend(make_steps(d.name, rev, specs))
        if new_ch:
            txn.write("choreographies", pd.concat([ch, frame_from_records("choreographies", new_ch)], ignore_index=True))
            txn.write("steps", pd.concat([st, frame_from_records("steps", new_st)], ignore_index=True))
        txn.import_report = {"source": str(src), "imported_at": now, "missing_files": sorted(summary.missing), "notes": []}
    return summary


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
    track_ids: dict[str, int] = {}
    order = cur.assign(_o=cur["release_order"].fillna(10**9)).sort_values(["dance_type", "_o", "name"], kind="stable")
    grouped = {k: g for k, g in steps.groupby(["choreography_id", "revision"], sort=False)}
    for r in order.itertuples():
        if r.dance_type not in DANCE_TYPES:
            raise DatasetError(f"{ds.root}: choreography {printable(repr(r.name))} has dance type {printable(repr(r.dance_type))}, not one of {list(DANCE_TYPES)}; nothing was written")
        tr = tracks.loc[r.track_id] if r.track_id in tracks.index else None
        if tr is not None and not pd.isna(tr["release_dance_id"]):
            did = int(tr["release_dance_id"])
        else:
            did = track_ids.setdefault(r.track_id, next_id[r.dance_type])
            next_id[r.dance_type] = max(next_id[r.dance_type], did + 1)
        g = grouped.get((r.choreography_id, r.revision))
        g = g.sort_values("position") if g is not None else steps.iloc[0:0]
        end_s = r.end_s if not pd.isna(r.end_s) else None
        if end_s is None:
            raise DatasetError(f"{ds.root}: choreography '{r.name}' has no end time; the release format needs end_pos")
        by_type.setdefault(r.dance_type, []).append({
            "name": r.name, "dance_type": r.dance_type, "dance_id": did,
            "start_pos": s_to_music_frame(float(r.start_s)), "end_pos": s_to_music_frame(float(end_s)),
            "movements": [str(c) for c in g["cau"]], "durations": [int(b) for b in g["n_beats"]],
        })

    clips = t["clips"].assign(_o=t["clips"]["release_row"].fillna(10**9)).sort_values(["_o", "clip_id"], kind="stable")
    lines = [",".join(CSV_COLUMNS)]
    for c in clips.itertuples():
        check_file_name(str(c.c3d_id), f"clip {printable(repr(c.clip_id))}: c3d_id")  # the CSV names the file raw_c3d/<c3d_id>.c3d
        if re.search(r'[,"\r\n]', str(c.cau)):
            raise DatasetError(f"{ds.root}: clip {printable(repr(c.clip_id))}: CAU {printable(repr(c.cau))} cannot be written as a CSV cell; nothing was written")
        hs = c.release_half_start_frame if not pd.isna(c.release_half_start_frame) else c.start_frame / 2 + 1
        he = c.release_half_end_frame if not pd.isna(c.release_half_end_frame) else c.end_frame / 2
        lines.append(",".join([c.c3d_id, c.cau, _fmt(hs), _fmt(he), _fmt(c.start_frame), _fmt(c.end_frame), "" if pd.isna(c.n_beats) else str(int(c.n_beats))]))

    # Every name that comes from the tables is checked before anything is written:
    # a key like '../../x' must not place a file outside the export.
    files: list[tuple[tuple[str, ...], bytes | Path]] = []
    for dt, dances in by_type.items():
        if dt not in DANCE_TYPES:
            raise DatasetError(f"{ds.root}: choreography {printable(repr(dances[0]['name']))} has dance type {printable(repr(dt))}, not one of {list(DANCE_TYPES)}; nothing was written")
        files.append((("choreography", f"{dt}.json"), json.dumps(dances).encode()))
    files.append((("movement_interval.csv",), "\r\n".join(lines).encode()))
    if copy_media:
        for tid, tr in tracks.iterrows():
            if isinstance(tr["sha256"], str) and not pd.isna(tr["release_dance_id"]):
                srcp = ds.resolve(tr["path"])
                if srcp.exists():
                    dt = str(tr["dance_type"])
                    if dt not in DANCE_TYPES:
                        raise DatasetError(f"{ds.root}: track {printable(repr(tid))} has dance type {printable(repr(dt))}, not one of {list(DANCE_TYPES)}; nothing was written")
                    files.append((("music", dt, f"{int(tr['release_dance_id'])}{srcp.suffix}"), srcp))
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


