"""Feature extraction over a dataset: parallel, cached, resumable; and the beat grids it stores.

Features of an audio file are cached under ``features/`` as Parquet files keyed
by the audio's SHA-256, the kind of feature and a hash of the settings and
versions that produced it (table ``features``). A track whose files exist is not
computed again; a changed tempo range re-runs only the trackers. Each finished
track is committed at once, so an interrupted run resumes where it stopped, and
a track that fails is reported without stopping the others.

With a cluster (:mod:`choreo.dataset.cluster`) the same jobs run on its workers: each
reads the track's audio from the dataset folder (a shared filesystem) or from an
fsspec URL of a copy of it (``data_url``), checks it against the track's SHA-256,
computes and sends the result back; this process alone commits, one transaction
per track as in a local run, so the cache keys and numbers are the same.

The tracker's beats become the track's ``detected`` grid in the ``beats`` table;
corrections (see :mod:`choreo.dataset.music.grid`) are stored as its ``corrected`` grid.
Which of them applies is decided in :mod:`choreo.dataset.music.placement`.
"""

from __future__ import annotations

import hashlib
import io
import json
import multiprocessing as mp
import resource
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from choreo.dataset.accounts import require
from choreo.dataset.choreography import latest
from choreo.dataset.media import MediaError, decode_audio, decode_audio_bytes
from choreo.dataset.music.extract import (
    ACT_FPS,
    CHROMA_FPS,
    Activations,
    Tracked,
    TrackingSettings,
    activation_settings,
    extract,
    settings_key,
    track_beats,
)
from choreo.dataset.music.grid import BeatGrid
from choreo.dataset.music.networks import threads_for
from choreo.dataset.music.placement import applicable_grid_rows, grid_from_rows
from choreo.dataset.records import DANCE_TYPES, Beat, DanceType, FeatureFile, known_dance_types
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import ConflictError, Dataset, DatasetError, utc_time
from choreo.dataset.timebase import MIN_AUDIO_S, beat_times_tempo_bpm

if TYPE_CHECKING:
    from choreo.dataset.cluster import Cluster

DEFAULT_BEATS_PER_BAR = {"W": 3, "C": 4, "R": 4, "T": 4}
# Used only when a dataset has fewer than MIN_DANCES annotated dances of a type [bpm].
FALLBACK_TEMPO_BPM = {"W": (60.0, 115.0), "T": (95.0, 160.0), "C": (90.0, 160.0), "R": (55.0, 125.0)}
TEMPO_SPREAD = (0.7, 1.3)  # around the annotations' median; excludes the octaves 0.5x and 2x
MIN_DANCES = 3
PITCH_CLASSES = ("C", "C#", "D", "D#", "E", "F", "F#", "G", "G#", "A", "A#", "B")


def beats_per_bar_by_type(declared: tuple[DanceType, ...] = ()) -> dict[str, int]:
    """Beats per bar of every dance type a dataset may use: the release's defaults, then its declared types'."""
    return {**DEFAULT_BEATS_PER_BAR, **{d.code: d.beats_per_bar for d in declared}}


@dataclass(frozen=True)
class TempoRange:
    min_bpm: float
    max_bpm: float
    source: str  # how it was chosen, for the report


def tempo_ranges(ds: Dataset, overrides: dict[str, tuple[float, float]] | None = None) -> dict[str, TempoRange]:
    """Tempo range per dance type: the median tempo the expert annotations imply, x0.7 to x1.3.

    ``overrides`` (dance type -> (min, max) bpm) win; a type the manifest declares uses its
    declared range (the dataset's own statement of its music); release types with fewer than
    MIN_DANCES annotated dances use FALLBACK_TEMPO_BPM. Raises DatasetError for an override of
    a type the dataset does not know.
    """
    declared = {d.code: d for d in ds.manifest().dance_types}
    unknown = sorted(set(overrides or {}) - set(known_dance_types(declared.values())))
    if unknown:
        raise DatasetError(
            f"{ds.root}: --tempo names unknown dance types {unknown}; known: "
            f"{list(known_dance_types(declared.values()))}"
        )
    t = ds.read_tables(["choreographies", "steps"])
    ch = latest(t["choreographies"])
    cur = t["steps"].merge(ch[["choreography_id", "revision"]], on=["choreography_id", "revision"])
    budget = cur.groupby("choreography_id")["n_beats"].sum()
    out: dict[str, TempoRange] = {}
    for dt in DANCE_TYPES:
        if overrides and dt in overrides:
            lo, hi = overrides[dt]
            out[dt] = TempoRange(float(lo), float(hi), "given")
            continue
        mine = ch[(ch["dance_type"] == dt) & ch["end_s"].notna()]
        span = (mine["end_s"] - mine["start_s"]).astype(float).to_numpy()
        beats = budget.reindex(mine["choreography_id"]).to_numpy(dtype=float)
        ok = (span > 0) & np.isfinite(beats)
        bpm = 60.0 * beats[ok] / span[ok]
        if bpm.size >= MIN_DANCES:
            med = float(np.median(bpm))
            out[dt] = TempoRange(
                round(med * TEMPO_SPREAD[0], 1),
                round(med * TEMPO_SPREAD[1], 1),
                f"annotations: median {med:.1f} bpm over {bpm.size} dances",
            )
        else:
            lo, hi = FALLBACK_TEMPO_BPM[dt]
            out[dt] = TempoRange(lo, hi, "default (too few annotated dances)")
    for code, d in declared.items():
        lo, hi = (overrides or {}).get(code, (d.min_bpm, d.max_bpm))
        out[code] = TempoRange(
            float(lo), float(hi), "given" if code in (overrides or {}) else "declared in the manifest"
        )
    return out


# -- feature files -----------------------------------------------------------------


def _rel(audio_sha: str, kind: str, key: str) -> str:
    return f"features/{audio_sha[:2]}/{audio_sha}.{kind}.{key}.parquet"


def _parquet(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    pq.write_table(pa.Table.from_pandas(df, preserve_index=False), buf, compression="zstd")
    return buf.getvalue()


def _act_frame(a: Activations) -> pd.DataFrame:
    return pd.DataFrame(
        {"beat": a.beat, "onset": a.onset, "downbeat_beat": a.downbeat[:, 0], "downbeat_downbeat": a.downbeat[:, 1]}
    )


def _chroma_frame(a: Activations) -> pd.DataFrame:
    return pd.DataFrame(a.chroma, columns=list(PITCH_CLASSES))


def _tracking_frame(tr: Tracked) -> pd.DataFrame:
    return pd.DataFrame({"time_s": tr.beat_times_s, "beat_in_bar": tr.beat_in_bar.astype(np.int64)})


def tracks_without_features(ds: Dataset) -> list[str]:
    """Tracks with audio whose activations or chroma (under the current settings) were never computed: a track can
    have a beat grid without them (the demo's exact grids, an imported or corrected grid)."""
    t = ds.read_tables(["tracks", "features"])
    tracks, f = t["tracks"], t["features"]
    key = settings_key(activation_settings())
    f = f[f["settings_key"] == key]
    done = set(f.loc[f["kind"] == "activations", "audio_sha256"]) & set(f.loc[f["kind"] == "chroma", "audio_sha256"])
    with_audio = tracks[tracks["sha256"].notna() & (tracks["sha256"].astype(str) != "")]
    return sorted(
        str(r.track_id) for r in with_audio.itertuples() if r.sha256 not in done and ds.resolve(str(r.path)).exists()
    )


def load_activations(ds: Dataset, track_id: str) -> Activations:
    """The cached activations and chroma of a track (raises DatasetError if not computed)."""
    tr = _track(ds, track_id)
    f = ds.read("features")
    key = settings_key(activation_settings())
    rows = {
        k: f[(f["audio_sha256"] == tr["sha256"]) & (f["kind"] == k) & (f["settings_key"] == key)]
        for k in ("activations", "chroma")
    }
    if any(r.empty for r in rows.values()):
        raise DatasetError(
            f"{ds.root}: track {track_id} has no features yet; run 'choreo features {ds.root} --tracks {track_id}'"
        )
    act = ds.read_parquet(rows["activations"].iloc[0]["path"])
    chroma = ds.read_parquet(rows["chroma"].iloc[0]["path"])
    return Activations(
        act["beat"].to_numpy(np.float32),
        act["onset"].to_numpy(np.float32),
        act[["downbeat_beat", "downbeat_downbeat"]].to_numpy(np.float32),
        chroma.to_numpy(np.float32),
        float(rows["activations"].iloc[0]["duration_s"]),
    )


def _track(ds: Dataset, track_id: str) -> pd.Series:
    tracks = ds.read("tracks")
    hit = tracks[tracks["track_id"] == track_id]
    if hit.empty:
        raise DatasetError(f"{ds.root}: no track '{track_id}'")
    return hit.iloc[0]


# -- the parallel run --------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    track_id: str
    dance_type: str
    audio_path: str
    audio_sha256: str
    act_key: str
    settings: TrackingSettings
    act_path: str | None  # absolute path of cached activations, when they exist
    # On a cluster: audio_path and act_path may be fsspec URLs, and the audio read is checked against audio_sha256.
    fetched: bool = False
    threads: int = 1  # cores the worker's extraction may use (networks.threads_for); the numbers do not depend on it


@dataclass
class JobResult:
    track_id: str
    ok: bool
    error: str = ""
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # what the audio decoder noticed, in the toolkit's words
    act: Activations | None = None
    tracked: Tracked | None = None
    computed_activations: bool = False
    duration_s: float = 0.0
    wall_s: float = 0.0
    timings_s: dict[str, float] = field(default_factory=dict)
    max_rss_mb: float = 0.0
    worker: str = ""  # the cluster worker that computed it (empty for local processes)


def _fetch_audio(job: Job, notes: list[str]) -> tuple[np.ndarray, int]:
    """A cluster worker's read: the bytes at the path or URL, checked against the track's SHA-256, decoded."""
    import fsspec

    try:
        with fsspec.open(job.audio_path, "rb") as fh:
            data = fh.read()
    except (OSError, ValueError, ImportError) as exc:  # ImportError: the URL's filesystem (s3fs, ...) is not installed
        raise MediaError(f"{job.audio_path}: cannot be read on this worker ({type(exc).__name__}: {exc})") from None
    # A stale or partial copy would store features under the wrong track's cache key.
    digest = hashlib.sha256(data).hexdigest()
    if digest != job.audio_sha256:
        raise MediaError(
            f"{job.audio_path}: the file read has SHA-256 {digest[:12]}..., the dataset records "
            f"{job.audio_sha256[:12]}... "
            "for this track; the copy the workers read is not the dataset's"
        )
    return decode_audio_bytes(data, job.audio_path, notes)


def _read_activations(act_path: str, fetched: bool) -> pd.DataFrame:
    if not fetched:
        return pq.read_table(act_path).to_pandas()
    import fsspec

    with fsspec.open(act_path, "rb") as fh:
        return pq.read_table(fh).to_pandas()


def _run_job(job: Job, on_step: Callable[[str, str], None] | None = None) -> JobResult:
    """Worker: compute what is missing for one track. Never raises; errors come back in the result.

    ``on_step(track_id, step)`` as each step starts (in this process only: a callback does not travel to another).
    """
    t0 = time.perf_counter()
    res = JobResult(job.track_id, ok=False)
    step = (lambda name: on_step(job.track_id, name)) if on_step else None
    try:
        if job.act_path is None:
            if step:
                step("decode")
            samples, rate = (
                _fetch_audio(job, res.notes) if job.fetched else decode_audio(Path(job.audio_path), res.notes)
            )
            res.timings_s["decode"] = time.perf_counter() - t0
            act = extract(samples, rate, threads=job.threads, on_step=step)
            del samples
            res.act, res.computed_activations = act, True
            res.timings_s.update(act.timings_s)
        else:
            a = _read_activations(job.act_path, job.fetched)
            act = Activations(
                a["beat"].to_numpy(np.float32),
                a["onset"].to_numpy(np.float32),
                a[["downbeat_beat", "downbeat_downbeat"]].to_numpy(np.float32),
                np.zeros((0, 12), np.float32),
                len(a) / ACT_FPS,
            )
        res.duration_s = act.duration_s
        if act.duration_s < MIN_AUDIO_S:
            res.warnings.append(
                f"audio lasts {act.duration_s:.1f} s, shorter than the {MIN_AUDIO_S:.0f} s music window ChoreoNet "
                "encodes"
            )
        if step:
            step("tracking")
        tracked = track_beats(act, job.settings)
        res.timings_s.update(tracked.timings_s)
        if tracked.beat_times_s.size < 2:
            raise MediaError(
                f"{job.audio_path}: no beats detected in {act.duration_s:.1f} s of audio (silent or without a beat?)"
            )
        res.tracked, res.ok = tracked, True
    except MediaError as exc:
        res.error = str(exc)
    except Exception as exc:  # one bad track must not stop the others
        res.error = f"{job.audio_path}: {type(exc).__name__}: {exc}"
    res.wall_s = time.perf_counter() - t0
    res.max_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    _release_memory()
    return res


def _release_memory() -> None:
    """Give freed heap back to the OS between tracks.

    Without it a worker's resident memory creeps up track after track (glibc keeps
    freed blocks); measured over 8 long tracks: 837 MB resident afterwards, 282 MB with it.
    """
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


@dataclass
class FeaturesSummary:
    results: list[JobResult]
    cached: list[str]
    skipped: list[str]  # tracks without audio
    ranges: dict[str, TempoRange]
    wall_s: float
    audio_s: float = 0.0

    @property
    def failed(self) -> list[JobResult]:
        return [r for r in self.results if not r.ok]

    def as_dict(self) -> dict:
        """The summary as JSON-ready data: per track its outcome, beats and tempo; the tempo ranges used."""
        tracks = []
        for r in self.results:
            beats = r.tracked.beat_times_s if r.ok and r.tracked is not None else None
            tracks.append(
                {
                    "track_id": r.track_id,
                    "ok": bool(r.ok),
                    "computed": bool(r.ok and r.computed_activations),
                    "duration_s": float(r.duration_s) if r.ok else None,
                    "wall_s": float(r.wall_s),
                    "n_beats": None if beats is None else int(len(beats)),
                    "tempo_bpm": None if beats is None or len(beats) < 2 else beat_times_tempo_bpm(beats),
                    "error": None if r.ok else r.error,
                    "warnings": list(r.warnings),
                    "notes": list(r.notes),
                    "worker": r.worker or None,
                }
            )
        return {
            "tempo_ranges": {
                k: {"min_bpm": v.min_bpm, "max_bpm": v.max_bpm, "source": v.source} for k, v in self.ranges.items()
            },
            "tracks": tracks,
            "cached": list(self.cached),
            "without_audio": list(self.skipped),
            "wall_s": self.wall_s,
        }

    def as_text(self) -> str:
        lines = [
            "tempo ranges: "
            + "; ".join(f"{k} {v.min_bpm:g}-{v.max_bpm:g} bpm ({v.source})" for k, v in self.ranges.items())
        ]
        for r in self.results:
            if r.ok and r.tracked is not None:  # a result that is ok has its beats
                bpm = beat_times_tempo_bpm(r.tracked.beat_times_s)
                what = "computed" if r.computed_activations else "re-tracked"
                lines.append(
                    f"  {r.track_id:12} {what:10} {r.duration_s:7.1f} s audio in {r.wall_s:5.1f} s "
                    f"({r.duration_s / max(r.wall_s, 1e-9):5.1f}x realtime), {len(r.tracked.beat_times_s)} beats, "
                    f"{bpm:.1f} bpm, peak {r.max_rss_mb:.0f} MB"
                )
            else:
                lines.append(
                    f"  {r.track_id:12} FAILED     " + (f"on worker {r.worker}: " if r.worker else "") + r.error
                )
            for w in r.warnings:
                lines.append(f"  {r.track_id:12} warning    {w}")
            for n in r.notes:
                lines.append(f"  {r.track_id:12} note       {n}")
        lines.append(
            f"{sum(r.ok for r in self.results)} tracks computed, {len(self.failed)} failed, {len(self.cached)} cached, "
            f"{len(self.skipped)} without audio; {self.wall_s:.1f} s"
        )
        return "\n".join(lines)


def run_features(
    ds: Dataset,
    track_ids: list[str] | None = None,
    workers: int = 2,
    tempo: dict[str, tuple[float, float]] | None = None,
    beats_per_bar: dict[str, int] | None = None,
    show_progress: bool = False,
    on_result: Callable[[JobResult], None] | None = None,
    cluster: "Cluster | None" = None,
    data_url: str | None = None,
    commit_batch: int = 1,
    *,
    actor: object = None,
    on_step: Callable[[str, str], None] | None = None,
) -> FeaturesSummary:
    """Compute the features of ``track_ids`` (default: every track with audio) that are not cached.

    ``cluster``: run the tracks on its workers instead of ``workers`` local processes. They read the
    dataset's files at ``data_url`` (an fsspec URL or path of a copy of the dataset folder) when given,
    else at the dataset's own path, which must then be on a filesystem every worker mounts there.
    ``commit_batch``: tracks per commit. A commit rewrites the features and beats tables, so its cost
    grows with the dataset; at thousands of tracks one commit per track, not the workers, bounds the
    job. Results wait in this process until their batch commits (a killed writer loses only those;
    a re-run computes them again), and whatever is waiting is committed when the run stops.

    ``actor``: with accounts, an admin's session (:func:`choreo.dataset.accounts.require`; None is not
    checked).
    ``on_result(result)`` is called once a track's result is in (committed, when it is one's turn to be); and
    ``on_step(track_id, step)`` as each step of a track starts (``decode``, ``front_end``, ``beat_rnn``, ...,
    ``tracking``, ``commit``), step by step where the tracks run in this process (one worker or one track),
    else ``commit`` only.
    """
    require(ds, actor, "manage_tracks")
    if commit_batch < 1:
        raise DatasetError(f"commit batch {commit_batch}: give at least 1 track per commit")
    t0 = time.perf_counter()
    tables = ds.read_tables(["tracks", "features", "beats"])
    tracks = tables["tracks"]
    if track_ids:
        unknown = sorted(set(track_ids) - set(tracks["track_id"]))
        if unknown:
            raise DatasetError(f"{ds.root}: no tracks {unknown}; known: {sorted(tracks['track_id'])[:10]}...")
        tracks = tracks[tracks["track_id"].isin(track_ids)]
    ranges = tempo_ranges(ds, tempo)
    bpb = beats_per_bar_by_type(ds.manifest().dance_types)
    unknown = sorted(set(beats_per_bar or {}) - set(bpb))
    if unknown:
        raise DatasetError(f"{ds.root}: --beats-per-bar names unknown dance types {unknown}; known: {list(bpb)}")
    bpb |= beats_per_bar or {}
    undeclared = tracks[~tracks["dance_type"].isin(list(ranges))]
    if len(undeclared):
        r = undeclared.iloc[0]
        raise DatasetError(
            f"{ds.root}: track {r['track_id']} has dance type {r['dance_type']!r}, which the manifest does not declare "
            f"(nothing computed); declare it: choreo dance-type add {ds.root} {r['dance_type']} --name NAME "
            "--beats-per-bar N --tempo MIN:MAX"
        )
    act_key = settings_key(activation_settings())
    have = {(r.audio_sha256, r.kind, r.settings_key): r.path for r in tables["features"].itertuples()}
    jobs, cached, skipped = [], [], []
    for r in tracks.itertuples():
        if not isinstance(r.sha256, str) or not ds.resolve(r.path).exists():
            skipped.append(r.track_id)
            continue
        rng = ranges[r.dance_type]
        st = TrackingSettings(rng.min_bpm, rng.max_bpm, int(bpb[r.dance_type]))
        trk_key = settings_key({"activations": act_key, "tracking": asdict(st)})
        act_ok = all(
            have.get((r.sha256, k, act_key)) and ds.resolve(have[(r.sha256, k, act_key)]).exists()
            for k in ("activations", "chroma")
        )
        trk_rel = have.get((r.sha256, "tracking", trk_key))
        if act_ok and trk_rel and ds.resolve(trk_rel).exists():
            cached.append(r.track_id)
            _sync_detected_grid(ds, r.track_id, trk_rel, st.beats_per_bar, tables["beats"])
            continue
        act_path = str(ds.resolve(have[(r.sha256, "activations", act_key)])) if act_ok else None
        jobs.append(Job(r.track_id, r.dance_type, str(ds.resolve(r.path)), r.sha256, act_key, st, act_path))

    if cluster is None:  # a cluster's workers are one thread each, as Dask starts them
        threads = threads_for(max(1, min(workers, len(jobs))))
        jobs = [replace(j, threads=threads) for j in jobs]
    results: list[JobResult] = []
    waiting: list[tuple[Job, JobResult]] = []
    bar = tqdm(total=len(jobs), desc="features", unit="track", disable=not show_progress)
    try:
        runs = _execute(jobs, workers, on_step) if cluster is None else _execute_on_cluster(ds, jobs, cluster, data_url)
        for res in runs:
            job = next(j for j in jobs if j.track_id == res.track_id)
            if res.ok:
                waiting.append((job, res))
                if len(waiting) >= commit_batch:
                    if on_step:
                        on_step(res.track_id, "commit")
                    commit_results(ds, waiting)
                    waiting = []
            results.append(res)
            if on_result:
                on_result(res)
            bar.set_postfix_str(
                f"{res.track_id} {res.wall_s:.1f}s"
                + (f" on {res.worker}" if res.worker else "")
                + ("" if res.ok else " FAILED")
            )
            bar.update()
    finally:
        bar.close()
        if waiting:
            commit_results(ds, waiting)
    summary = FeaturesSummary(results, cached, skipped, ranges, time.perf_counter() - t0)
    summary.audio_s = sum(r.duration_s for r in results)
    return summary


def _execute(jobs: list[Job], workers: int, on_step: Callable[[str, str], None] | None = None):
    """Results as they finish; in-process for one worker (simpler to debug), else a process pool."""
    if workers <= 1 or len(jobs) <= 1:
        for j in jobs:
            yield _run_job(j, on_step)
        return
    # spawn: workers start clean (no inherited ONNX sessions or locks); longest tracks first balances the load
    order = sorted(jobs, key=lambda j: -Path(j.audio_path).stat().st_size)
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        pending: set[Future] = {pool.submit(_run_job, j) for j in order}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    yield f.result()
        except BaseException:
            for f in pending:
                f.cancel()
            raise


def _execute_on_cluster(ds: Dataset, jobs: list[Job], cluster: "Cluster", data_url: str | None):
    """Results as the cluster's workers finish them; a track whose workers died is a failed result naming the last
    one."""
    root = ds.root.resolve()

    def where(path: str) -> str:
        if data_url is None:
            return path
        return data_url.rstrip("/") + "/" + Path(path).relative_to(root).as_posix()

    order = sorted(jobs, key=lambda j: -Path(j.audio_path).stat().st_size)  # longest tracks first, as locally
    remote = [
        replace(
            j, audio_path=where(j.audio_path), act_path=None if j.act_path is None else where(j.act_path), fetched=True
        )
        for j in order
    ]
    for out in cluster.map_unordered(_run_job, remote, labels=[f"features-{j.track_id}" for j in order]):
        res = (
            out.value
            if out.value is not None
            else JobResult(order[out.index].track_id, ok=False, error=f"{remote[out.index].audio_path}: {out.error}")
        )
        res.worker = out.worker
        yield res


def commit_result(ds: Dataset, job: Job, res: JobResult) -> None:
    """Write one track's files and rows; the commit makes them visible (resume point)."""
    commit_results(ds, [(job, res)])


def commit_results(ds: Dataset, done: list[tuple[Job, JobResult]]) -> None:
    """Write the tracks' files, then their rows in one transaction; the commit makes them visible (resume point)."""
    staged = [_stage(ds, job, res) for job, res in done]
    names = ", ".join(job.track_id for job, _ in done[:3]) + (f" and {len(done) - 3} more" if len(done) > 3 else "")
    with ds.transaction(f"features of {names}") as txn:
        f = txn.read("features")
        new = frame_from_records("features", [row for rows, _ in staged for row in rows])
        keys = set(zip(new["audio_sha256"], new["kind"], new["settings_key"]))
        f = f[[k not in keys for k in zip(f["audio_sha256"], f["kind"], f["settings_key"])]]
        txn.write("features", pd.concat([f, new], ignore_index=True))
        beats = txn.read("beats")
        for (job, _), (_, grid) in zip(done, staged):
            beats = _replace_grid(beats, job.track_id, "detected", grid)
        txn.write("beats", beats)


def _stage(ds: Dataset, job: Job, res: JobResult) -> tuple[list[FeatureFile], BeatGrid]:
    """One track's feature files written (invisible until a commit lists them), its rows and detected grid."""
    tracked = res.tracked
    if tracked is None:
        raise ValueError(f"{job.track_id}: a failed result has no beats to store ({res.error})")
    now = utc_time()
    rows: list[FeatureFile] = []
    if res.computed_activations and res.act is not None:
        settings = json.dumps(activation_settings(), sort_keys=True)
        for kind, frame, fps in (
            ("activations", _act_frame(res.act), ACT_FPS),
            ("chroma", _chroma_frame(res.act), CHROMA_FPS),
        ):
            rel = _rel(job.audio_sha256, kind, job.act_key)
            ds.write_blob(rel, _parquet(frame))
            spent = sum(v for k, v in res.timings_s.items() if ("chroma" in k) == (kind == "chroma") and "dbn" not in k)
            rows.append(
                FeatureFile(
                    audio_sha256=job.audio_sha256,
                    kind=kind,
                    settings_key=job.act_key,
                    settings_json=settings,
                    path=rel,
                    fps=float(fps),
                    n_rows=len(frame),
                    duration_s=res.duration_s,
                    compute_s=spent,
                    created_at=now,
                )
            )
    trk_settings = {"activations": job.act_key, "tracking": asdict(job.settings)}
    trk_key = settings_key(trk_settings)
    rel = _rel(job.audio_sha256, "tracking", trk_key)
    ds.write_blob(rel, _parquet(_tracking_frame(tracked)))
    rows.append(
        FeatureFile(
            audio_sha256=job.audio_sha256,
            kind="tracking",
            settings_key=trk_key,
            settings_json=json.dumps(trk_settings, sort_keys=True),
            path=rel,
            fps=None,
            n_rows=len(tracked.beat_times_s),
            duration_s=res.duration_s,
            compute_s=sum(v for k, v in res.timings_s.items() if "dbn" in k),
            created_at=now,
        )
    )
    return rows, BeatGrid(tracked.beat_times_s, tracked.beat_in_bar, job.settings.beats_per_bar)


def _replace_grid(beats: pd.DataFrame, track_id: str, which: str, grid: BeatGrid | None) -> pd.DataFrame:
    keep = beats[~((beats["track_id"] == track_id) & (beats["grid"] == which))]
    if grid is None or len(grid) == 0:
        return keep
    bars = grid.bar_index if grid.has_bars else None
    rows = [
        Beat(
            track_id=track_id,
            grid=which,
            beat_index=i,
            time_s=float(t),
            bar_index=None if bars is None else int(bars[i]),
            beat_in_bar=None if bars is None else int(grid.beat_in_bar[i]),
        )
        for i, t in enumerate(grid.times_s)
    ]
    return pd.concat([keep, frame_from_records("beats", rows)], ignore_index=True)


def _sync_detected_grid(ds: Dataset, track_id: str, trk_rel: str, beats_per_bar: int, beats: pd.DataFrame) -> None:
    """Make the stored detected grid the cached tracking result (after a settings change back, say)."""
    cur = beats[(beats["track_id"] == track_id) & (beats["grid"] == "detected")].sort_values("beat_index")
    cached = ds.read_parquet(trk_rel)
    if len(cur) == len(cached) and np.allclose(
        cur["time_s"].to_numpy(float), cached["time_s"].to_numpy(float), atol=1e-9
    ):
        return
    grid = BeatGrid(cached["time_s"].to_numpy(float), cached["beat_in_bar"].to_numpy(np.int64), beats_per_bar)
    with ds.transaction(f"detected grid of {track_id} from cache") as txn:
        txn.write("beats", _replace_grid(txn.read("beats"), track_id, "detected", grid))


# -- grids for the annotator and the CLI -------------------------------------------


def _grid_of(
    tracks: pd.DataFrame, beats: pd.DataFrame, track_id: str, which: str, root, declared: tuple[DanceType, ...] = ()
) -> tuple[str, BeatGrid]:
    hit = tracks[tracks["track_id"] == track_id]
    if hit.empty:
        raise DatasetError(f"{root}: no track '{track_id}'")
    tr = hit.iloc[0]
    found = applicable_grid_rows(beats[beats["track_id"] == track_id], which)
    if found is not None:
        g, rows = found
        try:
            return g, grid_from_rows(rows, beats_per_bar_by_type(declared).get(str(tr["dance_type"]), 4))
        except ValueError as exc:
            raise DatasetError(
                f"{root}: the {g} grid of {track_id} is not usable ({exc}); run 'choreo validate'"
            ) from None
    raise DatasetError(
        f"{root}: track {track_id} has no {'beat grid' if which == 'auto' else which + ' grid'}; run 'choreo features "
        f"{root} --tracks {track_id}'"
    )


def load_grid(ds: Dataset, track_id: str, which: str = "auto") -> tuple[str, BeatGrid]:
    """A track's grid: for ``auto`` the one that applies
    (:func:`choreo.dataset.music.placement.applicable_grid_rows`)."""
    t = ds.read_tables(["tracks", "beats"])
    return _grid_of(t["tracks"], t["beats"], track_id, which, ds.root, ds.manifest().dance_types)


def correct_grid(
    ds: Dataset, track_id: str, correction: Callable[[BeatGrid], BeatGrid], what: str
) -> tuple[str, BeatGrid, BeatGrid]:
    """Apply ``correction`` to the track's grid and store the result as its corrected grid.

    Read, correct and write happen in one transaction under the dataset lock, so
    two corrections run at once both apply, one after the other (no lost update).
    Returns (which grid was corrected, the grid before, the grid after).
    """
    with ds.transaction(f"{what} on the grid of {track_id}") as txn:
        tracks = txn.read("tracks")
        which, cur = _grid_of(tracks, txn.read("beats"), track_id, "auto", ds.root, txn.base.dance_types)
        new = correction(cur)
        _check_within_audio(tracks, track_id, new)
        txn.write("beats", _replace_grid(txn.read("beats"), track_id, "corrected", new))
    return which, cur, new


def _check_within_audio(tracks: pd.DataFrame, track_id: str, grid: BeatGrid | None) -> None:
    """A grid is the track's beats: one past the audio's end (the validator's error) is refused before it is stored."""
    from choreo.dataset.validate import END_TOLERANCE_S

    d = tracks.set_index("track_id")["duration_s"].get(track_id)
    if grid is None or not len(grid) or d is None or pd.isna(d):
        return
    late = np.flatnonzero(np.asarray(grid.times_s) > float(d) + END_TOLERANCE_S)
    if late.size:
        i = int(late[0])
        raise DatasetError(
            f"{track_id}: beat {i} of the grid is at {float(grid.times_s[i]):.2f} s, after the audio ends "
            f"({float(d):.2f} s); {late.size} beat{'s' if late.size != 1 else ''} past the end, nothing saved"
        )


def save_corrected_grid(
    ds: Dataset, track_id: str, grid: BeatGrid | None, expected: BeatGrid | None = None, *, actor: object = None
) -> None:
    """Store ``grid`` as the track's corrected grid (``None`` removes it, back to the detected one).

    ``expected`` is the grid the caller's edit started from (the app's candidate
    was built on it). If the track's grid is no longer that one, someone saved a
    correction in between, and :class:`ConflictError` (exit 3) is raised instead
    of overwriting it.
    ``actor``: with accounts, an admin's session (:func:`choreo.dataset.accounts.require`; None is not
    checked).
    """
    require(ds, actor, "manage_tracks")
    with ds.transaction(f"corrected grid of {track_id}" if grid is not None else f"reset grid of {track_id}") as txn:
        tracks, beats = txn.read("tracks"), txn.read("beats")
        if not (tracks["track_id"] == track_id).any():
            raise DatasetError(f"{ds.root}: no track '{track_id}'")
        _check_within_audio(tracks, track_id, grid)
        if expected is not None:
            try:
                which, now = _grid_of(tracks, beats, track_id, "auto", ds.root)
            except DatasetError:
                which, now = "no", None
            if now is None or not now.equals(expected):
                raise ConflictError(
                    f"{ds.root}: the grid of {track_id} changed since it was loaded (now the {which} grid, "
                    f"{0 if now is None else len(now)} beats; the edit started from {len(expected)} beats); "
                    "nothing was saved. Reload and apply the correction again."
                )
        txn.write("beats", _replace_grid(beats, track_id, "corrected", grid))
