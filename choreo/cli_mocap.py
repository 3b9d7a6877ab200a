"""``choreo mocap ...``: motion-capture commands, thin wrappers around the dataset operations of
:mod:`choreo.dataset.mocap`.

Exit codes are the toolkit's (see :mod:`choreo.cli`): 0 ok, 2 unusable input
(bad file, range, mapping; nothing written), 3 conflict, 4 internal error.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

EXIT_OK = 0


def _plain(v):
    """JSON-ready values: records as objects, numpy and pandas scalars as numbers, missing as null."""
    if dataclasses.is_dataclass(v):
        return {f.name: _plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):
        v = v.item()
    if v is None or (isinstance(v, float) and v != v) or str(v) == "<NA>":
        return None
    return v if isinstance(v, (str, int, float, bool)) else str(v)


def _print_json(obj) -> None:
    print(json.dumps(_plain(obj), indent=2))


def _open(a: argparse.Namespace):
    from choreo.dataset.store import Dataset

    return Dataset.open(a.ds)


def _settings(a: argparse.Namespace):
    from choreo.dataset.mocap.gaps import FillSettings
    from choreo.dataset.mocap.skeleton import SolveSettings

    try:
        fill = FillSettings(max_spline_gap_s=a.max_spline_gap_s, max_gap_s=a.max_gap_s)
    except ValueError as exc:
        from choreo.dataset.mocap.io import MocapError

        raise MocapError(str(exc)) from None
    return SolveSettings(fill=fill)


def cmd_add(a: argparse.Namespace) -> int:
    from choreo.dataset.mocap.ingest import add_c3d_files

    ids = [a.id] if a.id else None
    if ids and len(a.files) != 1:
        from choreo.dataset.mocap.io import MocapError

        raise MocapError("--id names one file; give exactly one FILE with it")
    res = add_c3d_files(_open(a), [Path(f) for f in a.files], ids)
    if a.format == "json":
        _print_json(res)
        return EXIT_OK
    for r in res:
        print(
            f"{r.status:9} {r.c3d_id}: {r.n_frames} frames at {r.frame_rate_hz:g} Hz, {r.n_markers} markers, "
            f"{r.markers_with_gaps} with gaps"
        )
        for note in r.notes:
            print(f"choreo: note: {note}", file=sys.stderr)
    return EXIT_OK


def cmd_gaps(a: argparse.Namespace) -> int:
    from choreo.dataset.mocap.ingest import gaps_table, load_markers
    from choreo.dataset.mocap.roles import fill_file

    ds = _open(a)
    df = gaps_table(ds, a.c3d or None, only_gaps=not a.all)
    if a.format == "json":
        out = {"markers": df.to_dict("records")}
        if a.fill:
            settings = _settings(a).fill
            out["filled"] = [
                {"c3d_id": c, **_plain(g)}
                for c in (a.c3d or sorted(set(df["c3d_id"])))
                for g in fill_file(load_markers(ds, c)[0], settings).gaps
            ]
        _print_json(out)
        return EXIT_OK
    if df.empty:
        print("no marker has gaps")
    for r in df.itertuples():
        where = (
            ""
            if r.longest_gap_start_frame is None or str(r.longest_gap_start_frame) == "<NA>"
            else f" at frames [{r.longest_gap_start_frame}, {r.longest_gap_start_frame + r.longest_gap_frames})"
        )
        print(
            f"{r.c3d_id:14} {r.label:6} missing {r.missing_share:7.2%} ({r.n_missing_frames} frames) in {r.n_gaps} "
            f"gaps, longest {r.longest_gap_frames}{where}"
        )
    if a.fill:
        settings = _settings(a).fill
        for c3d_id in a.c3d or sorted(set(df["c3d_id"])):
            d, _ = load_markers(ds, c3d_id)
            res = fill_file(d, settings)
            for g in res.gaps:
                print(f"{c3d_id:14} {g.label:6} [{g.start_frame}, {g.end_frame}) {g.method}")
    return EXIT_OK


def cmd_clip(a: argparse.Namespace) -> int:
    from choreo.dataset.mocap import clips

    ds = _open(a)
    if a.clip_command == "add":
        c = clips.add_clip(ds, a.clip_id, a.cau, a.c3d, a.start_frame, a.end_frame, a.beats)
        print(
            f"added clip {c.clip_id}: {c.cau} in {c.c3d_id} frames [{c.start_frame!r}, {c.end_frame!r}) at "
            f"{c.frame_rate_hz:g} Hz"
        )
    elif a.clip_command == "edit":
        c = clips.edit_clip(ds, a.clip_id, cau=a.cau, start_frame=a.start_frame, end_frame=a.end_frame, n_beats=a.beats)
        print(
            f"edited clip {c.clip_id}: {c.cau} in {c.c3d_id} frames [{c.start_frame!r}, {c.end_frame!r}), {c.n_beats} "
            "beats"
        )
    else:
        clips.delete_clip(ds, a.clip_id)
        print(f"deleted clip {a.clip_id}")
    return EXIT_OK


def cmd_skeleton(a: argparse.Namespace) -> int:
    from choreo.dataset.mocap.roles import read_mapping
    from choreo.dataset.mocap.skeleton_store import solve_skeletons

    res = solve_skeletons(_open(a), a.c3d or None, _settings(a), read_mapping(a.mapping), force=a.force)
    if a.format == "json":
        _print_json(res)
        return EXIT_OK
    for r in res:
        fk = (
            "no joint solved"
            if r.fk_mean_error_mm is None
            else f"FK joint-centre error mean {r.fk_mean_error_mm:.1f} mm, p95 {r.fk_p95_error_mm:.1f} mm"
        )
        print(f"{r.status:10} {r.c3d_id}: {r.n_frames} frames, {fk} (settings {r.settings_hash})")
        for u in r.unsolved:
            print(f"choreo: warning: {r.c3d_id} not solved: {u}", file=sys.stderr)
    return EXIT_OK


def cmd_beats(a: argparse.Namespace) -> int:
    from choreo.dataset.mocap.beats import BeatSettings
    from choreo.dataset.mocap.clip_beats import detect_kinematic_beats
    from choreo.dataset.mocap.roles import read_mapping

    settings = BeatSettings()
    res, skipped = detect_kinematic_beats(_open(a), a.clip or None, settings, read_mapping(a.mapping))
    if a.format == "json":
        _print_json({"method": settings.signature(), "clips": res, "skipped": list(skipped)})
        return EXIT_OK
    print(f"method: {settings.signature()}")
    for r in res:
        hit = (
            ""
            if r.beat_hit_share is None
            else f", {r.beat_hit_share:.0%} of its beats within {settings.tolerance_s:g} s of one"
        )
        print(f"{r.clip_id:20} {r.n_kinematic_beats:3} kinematic beats, {r.n_beats if r.n_beats else '?'} musical{hit}")
    for s in skipped:
        print(f"choreo: warning: skipped {s}", file=sys.stderr)
    return EXIT_OK


def cmd_export_bvh(a: argparse.Namespace) -> int:
    from choreo.dataset.mocap.export import export_bvh
    from choreo.dataset.mocap.roles import read_mapping

    n, unsolved = export_bvh(_open(a), a.target, Path(a.out), a.unit, _settings(a), read_mapping(a.mapping))
    print(f"wrote {n} frames of {a.target} to {a.out}")
    for u in unsolved:
        print(f"choreo: warning: not solved (rest pose or nearest solved frame held): {u}", file=sys.stderr)
    return EXIT_OK


def cmd_export_c3d(a: argparse.Namespace) -> int:
    from choreo.dataset.mocap.export import export_c3d
    from choreo.dataset.mocap.roles import read_mapping

    n = export_c3d(_open(a), a.target, Path(a.out), a.what, _settings(a), read_mapping(a.mapping), filled=a.filled)
    print(f"wrote {n} frames of {a.target} ({a.what}) to {a.out}")
    return EXIT_OK


def cmd_plot(a: argparse.Namespace) -> int:
    from choreo.dataset.mocap.export import plot
    from choreo.dataset.mocap.roles import read_mapping

    n = plot(_open(a), a.target, Path(a.output), a.what, a.max_frames, _settings(a), read_mapping(a.mapping))
    print(f"wrote a {n}-frame animation of {a.target} ({a.what}) to {a.output}")
    return EXIT_OK


def _solver_options(s: argparse.ArgumentParser) -> None:
    s.add_argument("--mapping", help="JSON file {role: your marker label} for marker sets other than Plug-in Gait")
    s.add_argument(
        "--max-spline-gap-s", type=float, default=0.25, help="spline-fill gaps up to this long [s] (default 0.25)"
    )
    s.add_argument("--max-gap-s", type=float, default=2.0, help="never fill gaps longer than this [s] (default 2.0)")


def register(sub) -> None:
    """Add the ``mocap`` command group to the top-level subparsers."""
    m = sub.add_parser(
        "mocap", help="motion capture: add C3D files, gaps, clips, skeleton, beats, BVH/C3D export, plots"
    )
    ms = m.add_subparsers(dest="mocap_command", required=True)

    s = ms.add_parser("add", help="store C3D files and record their markers, frame rate, units and gaps")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("files", nargs="+", help="C3D files (each one's id is its name without .c3d, unless --id)")
    s.add_argument("--id", help="key of the file (default: its stem); with one FILE only")
    s.add_argument("--format", choices=("text", "json"), default="text")
    s.set_defaults(func=cmd_add)

    s = ms.add_parser(
        "gaps", help="per-marker gap report (share missing, longest gap, where); --fill shows what filling does"
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("c3d", nargs="*", help="C3D ids (default: all)")
    s.add_argument("--all", action="store_true", help="list markers without gaps too")
    s.add_argument("--fill", action="store_true", help="show each gap's fill: spline, rigid body, or left and why")
    _solver_options(s)
    s.add_argument("--format", choices=("text", "json"), default="text")
    s.set_defaults(func=cmd_gaps)

    s = ms.add_parser(
        "clip", help="define, edit or delete CAU clips (frame ranges of a C3D file, fractional frames kept)"
    )
    cs = s.add_subparsers(dest="clip_command", required=True)
    c = cs.add_parser("add")
    c.add_argument("ds", help="the dataset directory")
    c.add_argument("clip_id", help="the new clip's id, e.g. W-3-1@14")
    c.add_argument("--cau", required=True)
    c.add_argument("--c3d", required=True, help="C3D id")
    c.add_argument("--start-frame", type=float, required=True, help="first mocap frame (0 = first stored frame)")
    c.add_argument("--end-frame", type=float, required=True, help="end frame, exclusive")
    c.add_argument("--beats", type=int, help="beats the clip lasts")
    c.set_defaults(func=cmd_clip)
    c = cs.add_parser("edit")
    c.add_argument("ds", help="the dataset directory")
    c.add_argument("clip_id", help="the clip to change")
    c.add_argument("--cau")
    c.add_argument("--start-frame", type=float)
    c.add_argument("--end-frame", type=float)
    c.add_argument("--beats", type=int)
    c.set_defaults(func=cmd_clip)
    c = cs.add_parser("delete")
    c.add_argument("ds", help="the dataset directory")
    c.add_argument("clip_id", help="the clip to delete")
    c.set_defaults(func=cmd_clip)

    s = ms.add_parser(
        "skeleton",
        help="solve the Plug-in Gait skeleton of C3D files (default: every file a clip uses); stored, reused while "
        "current",
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("c3d", nargs="*", help="C3D ids (default: every file a clip uses)")
    s.add_argument("--force", action="store_true", help="solve again even when a current skeleton is stored")
    _solver_options(s)
    s.add_argument("--format", choices=("text", "json"), default="text")
    s.set_defaults(func=cmd_skeleton)

    s = ms.add_parser("beats", help="detect and store kinematic beats of clips, compared with their beat counts")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("clip", nargs="*", help="clip ids (default: all with a stored file)")
    s.add_argument("--mapping")
    s.add_argument("--format", choices=("text", "json"), default="text")
    s.set_defaults(func=cmd_beats)

    s = ms.add_parser("export-bvh", help="write a clip's (or C3D file's) skeleton motion as BVH")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("target", help="clip id or C3D id")
    s.add_argument("out", help="the BVH file to write")
    s.add_argument("--unit", choices=("mm", "cm", "m"), default="cm", help="length unit of the BVH (default cm)")
    _solver_options(s)
    s.set_defaults(func=cmd_export_bvh)

    s = ms.add_parser("export-c3d", help="write a clip's markers or joint centres as a C3D file")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("target", help="clip id or C3D id")
    s.add_argument("out", help="the C3D file to write")
    s.add_argument("--what", choices=("markers", "joints"), default="markers")
    s.add_argument("--filled", action="store_true", help="markers gap-filled (in template role order)")
    _solver_options(s)
    s.set_defaults(func=cmd_export_c3d)

    s = ms.add_parser("plot", help="a plotly 3D animation of a clip's markers or skeleton, as HTML")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("target", help="clip id or C3D id")
    s.add_argument("-o", "--output", required=True, help="HTML file to write")
    s.add_argument("--what", choices=("markers", "skeleton"), default="skeleton")
    s.add_argument("--max-frames", type=int, default=200, help="subsample to at most this many animation frames")
    _solver_options(s)
    s.set_defaults(func=cmd_plot)
