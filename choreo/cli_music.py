"""``choreo features``, ``choreo grid`` and ``choreo plot``: music analysis from the command line."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from choreo.dataset.store import DatasetError


def _pairs(values: list[str] | None, what: str, parse) -> dict:
    out = {}
    for v in values or []:
        if "=" not in v:
            raise DatasetError(f"--{what} expects TYPE=VALUE (e.g. W=80:100), got {v!r}")
        k, val = v.split("=", 1)
        if not k:
            raise DatasetError(f"--{what}: no dance type before '=' in {v!r}")
        try:
            out[k] = parse(val)
        except ValueError:
            raise DatasetError(f"--{what}: cannot use {val!r} for dance type {k}") from None
    return out


def _range(v: str) -> tuple[float, float]:
    lo, hi = (float(x) for x in v.split(":"))
    if not 0 < lo < hi < float("inf"):
        raise ValueError(v)
    return lo, hi


def _bar(v: str) -> int:
    n = int(v)
    if n < 2:  # the downbeat tracker's bar has at least two beats
        raise ValueError(v)
    return n


def cmd_features(a: argparse.Namespace) -> int:
    from choreo.dataset.music.pipeline import run_features
    from choreo.dataset.store import Dataset

    tracks = [t for arg in a.tracks or [] for t in arg.split(",") if t]
    ds = Dataset.open(a.ds)
    opts = dict(
        workers=a.workers,
        tempo=_pairs(a.tempo, "tempo", _range),
        beats_per_bar=_pairs(a.beats_per_bar, "beats-per-bar", _bar),
        show_progress=sys.stderr.isatty(),
        commit_batch=a.commit_batch,
    )
    if a.data_url and not a.cluster:
        raise DatasetError("--data-url is where cluster workers read the dataset's files; it needs --cluster")
    if a.cluster:
        from choreo.dataset.cluster import Cluster

        with Cluster(a.cluster) as cluster:
            print(cluster.banner(""), file=sys.stderr)
            summary = run_features(ds, tracks or None, cluster=cluster, data_url=a.data_url, **opts)
    else:
        summary = run_features(ds, tracks or None, **opts)
    if a.format == "json":
        print(json.dumps(summary.as_dict(), indent=2))
    else:
        print(summary.as_text())
    return 1 if summary.failed else 0


GRID_OPS = ("show", "score", "halve", "double", "shift-bars", "shift-phase", "insert", "delete", "retrack", "reset")


def _tempo(grid) -> str:
    return f"{grid.tempo_bpm():.1f} bpm" if len(grid) > 1 else "no tempo (fewer than two beats)"


def cmd_grid(a: argparse.Namespace) -> int:
    from choreo.dataset.music import grid as g
    from choreo.dataset.music.extract import ACT_FPS
    from choreo.dataset.music.pipeline import correct_grid, load_activations, load_grid, save_corrected_grid
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    need = {"shift-bars": 1, "shift-phase": 1, "insert": 1, "delete": 1, "retrack": 4}.get(a.op, 0)
    if len(a.args) != need:
        raise DatasetError(f"grid {a.op} takes {need} argument(s), got {len(a.args)}: see 'choreo grid --help'")
    if a.op == "reset":
        save_corrected_grid(ds, a.track, None)
        print(f"{a.track}: corrected grid removed; the detected grid applies")
        return 0
    try:
        nums = [float(x) for x in a.args]
    except ValueError:
        raise DatasetError(f"grid {a.op}: arguments must be numbers, got {a.args}") from None
    if not all(math.isfinite(x) for x in nums):
        raise DatasetError(f"grid {a.op}: arguments must be finite numbers, got {a.args}")
    if a.op in ("shift-bars", "delete") and not all(x.is_integer() and abs(x) < 2**31 for x in nums):
        raise DatasetError(f"grid {a.op}: the argument must be a whole number, got {a.args[0]}")
    if a.op == "score":
        from choreo.dataset.exchange.score import score_beats

        _, ref = load_grid(ds, a.track, "corrected")
        _, est = load_grid(ds, a.track, "detected")
        sc = score_beats(ref.times_s, est.times_s, f"{ds.root}: {a.track}")
        print(
            json.dumps({"track_id": a.track, **sc.as_dict()}, indent=2)
            if a.format == "json"
            else f"{a.track}: {sc.as_text()}"
        )
        return 0
    if a.op == "show":
        which, cur = load_grid(ds, a.track)
        if a.format == "json":
            print(
                json.dumps(
                    {
                        "track_id": a.track,
                        "grid": which,
                        "tempo_bpm": cur.tempo_bpm() if len(cur) > 1 else None,
                        "beats_per_bar": cur.beats_per_bar,
                        "beats": [
                            {
                                "beat_index": i,
                                "time_s": float(cur.times_s[i]),
                                "beat_in_bar": int(cur.beat_in_bar[i]) or None,
                            }
                            for i in range(min(len(cur), a.limit))
                        ],
                    },
                    indent=2,
                )
            )
            return 0
        print(f"{a.track}: {which} grid, {len(cur)} beats, {_tempo(cur)}, {cur.beats_per_bar} beats per bar")
        for i in range(min(len(cur), a.limit)):
            print(f"  {i:4d} {cur.times_s[i]:9.3f} s  beat {cur.beat_in_bar[i]}")
        return 0
    act = load_activations(ds, a.track).beat if a.op == "retrack" else None

    def retrack(cur):
        if act is None:  # read above, for this op only
            raise ValueError("re-tracking needs the track's activations")
        return g.retrack_region(cur, act, ACT_FPS, *nums)

    op = {
        "halve": lambda cur: g.halve(cur, keep=a.keep),
        "double": lambda cur: g.double(cur),
        "shift-bars": lambda cur: g.shift_bars(cur, int(nums[0])),
        "shift-phase": lambda cur: g.shift_phase(cur, nums[0]),
        "insert": lambda cur: g.insert_beat(cur, nums[0]),
        "delete": lambda cur: g.delete_beat(cur, int(nums[0])),
        "retrack": retrack,
    }[a.op]

    def correction(cur):
        try:
            return op(cur)
        except ValueError as exc:
            raise DatasetError(f"grid {a.op} on {a.track}: {exc}") from None

    # Read, correct and write under the dataset lock: two corrections at once both apply.
    which, cur, new = correct_grid(ds, a.track, correction, f"grid {a.op} {' '.join(a.args)}".strip())
    print(
        f"{a.track}: {a.op} of the {which} grid -> corrected grid of {len(new)} beats ({len(cur)} before), "
        f"{_tempo(new)}"
    )
    return 0


def cmd_plot(a: argparse.Namespace) -> int:
    from choreo.dataset.choreography import latest, steps_of
    from choreo.dataset.media import MediaError, decode_audio
    from choreo.dataset.music.align import align_dance
    from choreo.dataset.music.figure import envelope, track_figure
    from choreo.dataset.music.pipeline import load_activations, load_grid
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    t = ds.read_tables(["tracks", "choreographies", "steps"])
    hit = t["tracks"][t["tracks"]["track_id"] == a.track]
    if hit.empty:
        raise DatasetError(f"{ds.root}: no track '{a.track}'")
    tr = hit.iloc[0]
    try:
        samples, rate = decode_audio(ds.resolve(tr["path"]))
    except MediaError as exc:
        raise DatasetError(str(exc)) from None
    try:
        act = load_activations(ds, a.track)
    except DatasetError:
        act = None
    try:
        which, grid = load_grid(ds, a.track)
    except DatasetError:
        which, grid = None, None
    steps, offset = None, 0
    if a.dance:
        ch = latest(t["choreographies"])
        row = ch[ch["name"] == a.dance]
        if row.empty:
            raise DatasetError(f"{ds.root}: no dance '{a.dance}'")
        row = row.iloc[0]
        steps = steps_of(t["steps"], row["choreography_id"], int(row["revision"]))
        if grid is not None:
            offset = align_dance(float(row["start_s"]), None, int(steps["n_beats"].sum()), grid.times_s).nearest_beat
    fig = track_figure(
        f"{tr['title']} ({a.track})" + (f" - {a.dance}" if a.dance else "") + (f" - {which} grid" if which else ""),
        len(samples) / rate,
        envelope(samples, rate),
        act,
        grid,
        steps,
        offset,
    )
    out = Path(a.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.write_html(out, include_plotlyjs=True)
    print(f"wrote {out}")
    return 0


def cmd_track_add(a: argparse.Namespace) -> int:
    from choreo.dataset.store import Dataset
    from choreo.dataset.tracks import add_track
    from choreo.dataset.validate import TRUNCATION_TOLERANCE_S

    ds = Dataset.open(a.ds)
    for f in a.files:
        t = add_track(ds, Path(f), a.type, title=a.title if len(a.files) == 1 else None)
        print(
            f"added track {t.track_id}: {t.title}, {t.duration_s:.1f} s, {t.sample_rate_hz} Hz, {t.n_channels} channels"
        )
        claimed, decoded = t.header_duration_s, t.duration_s  # both known for a track just added
        if claimed is not None and decoded is not None and abs(claimed - decoded) > TRUNCATION_TOLERANCE_S:
            # validate's error, said at once
            print(
                f"warning: {f}: the header claims {t.header_duration_s:.2f} s but only {t.duration_s:.2f} s decode; "
                "the file looks cut short (choreo validate reports it as file.audio_truncated)",
                file=sys.stderr,
            )
    return 0


def register(sub) -> None:
    s = sub.add_parser("track-add", help="add music files (MP3, WAV, FLAC, OGG) to a dataset")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("files", nargs="+", help="music files (MP3, WAV, FLAC, OGG; checked by their content)")
    s.add_argument(
        "--type", required=True, help="dance type: C, R, T, W or one the dataset declares (choreo dance-type add)"
    )
    s.add_argument("--title")
    s.set_defaults(func=cmd_track_add)

    s = sub.add_parser(
        "features", help="compute madmom features and beat grids of the dataset's tracks (cached, parallel)"
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("--tracks", action="append", help="track ids (comma-separated or repeated); default: all with audio")
    s.add_argument("--workers", type=int, default=2)
    s.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="run on a Dask cluster: a scheduler address (tcp://HOST:8786) or local:N "
        "(a local cluster of N workers); default: --workers local processes",
    )
    s.add_argument(
        "--data-url",
        metavar="URL",
        help="with --cluster: where the workers read the dataset folder (an fsspec URL such as "
        "s3://bucket/my-dataset, or a path); default: the dataset's own path, on a filesystem they share",
    )
    s.add_argument(
        "--tempo", action="append", metavar="TYPE=MIN:MAX", help="tempo range of a dance type [bpm], e.g. W=80:100"
    )
    s.add_argument(
        "--beats-per-bar",
        action="append",
        metavar="TYPE=N",
        help="beats per bar of a dance type (default W=3, others 4)",
    )
    s.add_argument(
        "--commit-batch",
        type=int,
        default=1,
        metavar="N",
        help="tracks per commit (default 1): each commit rewrites the features and beats tables, so for thousands of "
        "tracks "
        "commit them in batches; a killed run loses only the batch not yet committed",
    )
    s.add_argument("--format", choices=("text", "json"), default="text")
    s.set_defaults(func=cmd_features)

    s = sub.add_parser(
        "grid",
        help="show or correct a track's beat grid (the corrected grid is kept beside the detected one)",
        description="Operations: show; score (mir_eval F-measure, CMLt, AMLt of the detected grid against the "
        "corrected one); halve [--keep 1]; double; shift-bars K; shift-phase FRACTION; insert TIME_S; "
        "delete INDEX; retrack START_S END_S MIN_BPM MAX_BPM; reset (drop the corrected grid).",
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("track", help="track id, e.g. W-12")
    s.add_argument("op", choices=GRID_OPS, help="the operation (see above)")
    s.add_argument("args", nargs="*", help="the operation's arguments (see above)")
    s.add_argument("--keep", type=int, default=0, help="halve: keep beats 0, 2, 4... (0) or 1, 3, 5... (1)")
    s.add_argument("--limit", type=int, default=20, help="show: beats to print")
    s.add_argument("--format", choices=("text", "json"), default="text", help="show, score: how to print")
    s.set_defaults(func=cmd_grid)

    s = sub.add_parser("plot", help="write a track's figure (waveform, activations, beats, chroma, CAU steps) as HTML")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("track", help="track id, e.g. W-12")
    s.add_argument("--dance", help="draw this dance's steps over the beats")
    s.add_argument("-o", "--output", required=True)
    s.set_defaults(func=cmd_plot)
