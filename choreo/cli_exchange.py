"""``choreo export-beats``, ``import-beats``, ``export-steps``, ``import-steps``, ``export-labelstudio``,
``import-labelstudio``: exchange with Audacity, Sonic Visualiser, JAMS, ELAN and Label Studio.

The format follows the file's suffix: .txt (Audacity labels), .csv and .svl (Sonic Visualiser
layers), .jams (beats only), .eaf (ELAN: steps and beats tiers).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from choreo.dataset.store import DatasetError


def _read_bytes(path: str, what: str) -> bytes:
    from choreo.dataset.exchange.checks import MAX_EXCHANGE_BYTES
    from choreo.dataset.store import read_regular

    try:
        return read_regular(Path(path), MAX_EXCHANGE_BYTES, what)
    except FileNotFoundError:
        raise DatasetError(f"{path}: no such file") from None


def _read_text(path: str, what: str) -> str:
    try:
        return _read_bytes(path, what).decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def _warn(msg: str) -> None:
    print(f"choreo: warning: {msg}", file=sys.stderr)


def _suffix(path: str, allowed: tuple[str, ...]) -> str:
    s = Path(path).suffix.lower()
    if s not in allowed:
        raise DatasetError(f"{path}: unknown format {s or '(no suffix)'}; use one of {', '.join(allowed)}")
    return s


def _segments(path: str, allowed: tuple[str, ...]):
    from choreo.dataset.exchange import elan, labels
    from choreo.dataset.exchange.beats_jams import read_jams

    s = _suffix(path, allowed)
    if s == ".eaf":
        return elan.read_eaf(Path(path))
    if s == ".svl":  # XML: the parser reads the encoding from the document
        return labels.read_svl(_read_bytes(path, "label file"), path)
    text = _read_text(path, "label file")
    if s == ".jams":
        return read_jams(text, path)
    return labels.FORMATS[s][0](text, path)


def cmd_export_beats(a: argparse.Namespace) -> int:
    from choreo.dataset.exchange import labels
    from choreo.dataset.exchange.beats_jams import write_jams
    from choreo.dataset.exchange.segments import beat_segments
    from choreo.dataset.music.pipeline import load_grid
    from choreo.dataset.store import Dataset, atomic_write_bytes

    ds = Dataset.open(a.ds)
    s = _suffix(a.output, (".txt", ".csv", ".svl", ".jams"))
    if s == ".jams":
        tr = ds.read("tracks").set_index("track_id")
        if a.track not in tr.index:
            raise DatasetError(f"{ds.root}: no track '{a.track}'")
        grids = {}
        for which in ("detected", "corrected") if a.grid == "auto" else (a.grid,):
            try:
                grids[which] = load_grid(ds, a.track, which)[1]
            except DatasetError:
                if a.grid != "auto":
                    raise
        if not grids:
            raise DatasetError(
                f"{ds.root}: track {a.track} has no beat grid; run 'choreo features {ds.root} --tracks {a.track}'"
            )
        row = tr.loc[a.track]
        duration = (
            float(row["duration_s"])
            if row["duration_s"] is not None and str(row["duration_s"]) != "<NA>"
            else max(g.times_s[-1] for g in grids.values())
        )
        text = write_jams(grids, duration, str(row["title"]), a.track)
        what = " and ".join(f"{w} ({len(g)} beats)" for w, g in grids.items())
    else:
        which, grid = load_grid(ds, a.track, a.grid)
        text = labels.FORMATS[s][1](beat_segments(grid), f"{a.track} {which} beats")
        what = f"{which} ({len(grid)} beats)"
    atomic_write_bytes(Path(a.output), text.encode("utf-8"))
    print(f"wrote the {what} grid of {a.track} to {a.output}")
    return 0


def cmd_import_beats(a: argparse.Namespace) -> int:
    from choreo.dataset.exchange.apply import import_beats
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    got = _segments(a.file, (".txt", ".csv", ".svl", ".jams", ".eaf"))
    beats = got.beats if hasattr(got, "beats") else got
    grid, before = import_beats(ds, a.track, beats, a.file)
    was = f"{len(before)} beats before" if before is not None else "no grid before"
    print(f"{a.track}: corrected grid of {len(grid)} beats from {a.file} ({was}), {grid.tempo_bpm():.1f} bpm")
    return 0


def cmd_export_steps(a: argparse.Namespace) -> int:
    from choreo.dataset.exchange import elan, labels
    from choreo.dataset.exchange.apply import dance_on_grid
    from choreo.dataset.exchange.segments import beat_segments
    from choreo.dataset.store import Dataset, atomic_write_bytes

    ds = Dataset.open(a.ds)
    s = _suffix(a.output, (".txt", ".csv", ".svl", ".eaf"))
    d = dance_on_grid(ds, a.dance)
    segs = d.segments()
    if s == ".eaf":
        tr = ds.read("tracks").set_index("track_id").loc[d.track_id]
        media = ds.resolve(str(tr["path"])) if tr["sha256"] is not None and str(tr["sha256"]) != "<NA>" else None
        elan.write_eaf(Path(a.output), segs, beat_segments(d.grid), media, d.annotator)
    else:
        atomic_write_bytes(
            Path(a.output), labels.FORMATS[s][1](segs, f"{d.name} revision {d.revision}").encode("utf-8")
        )
    print(f"wrote {len(segs)} steps of {d.name} (revision {d.revision}, on the {d.which_grid} grid) to {a.output}")
    return 0


IMPORT_ORIGINS = {".txt": "audacity", ".csv": "sonic-visualiser", ".svl": "sonic-visualiser", ".eaf": "elan"}
"""The tool a steps file comes from, by suffix: its revision's origin is 'import:<tool>'."""


def cmd_import_steps(a: argparse.Namespace) -> int:
    from choreo.cli_users import acting_as
    from choreo.dataset.exchange.apply import import_new_dance, import_steps
    from choreo.dataset.exchange.checks import clean_name
    from choreo.dataset.store import Dataset

    if a.new:  # DS --new --track TRACK --dance-type T FILE: the one positional after DS is the file
        if len(a.dance_file) != 1:
            raise DatasetError("with --new give the dataset and the file only: import-steps DS --new --track T FILE")
        if not (a.track and a.dance_type):
            raise DatasetError("--new needs --track TRACK and --dance-type T (add the track first with track-add)")
        a.dance, a.file = None, a.dance_file[0]
    else:
        if a.track or a.dance_type or a.name:
            raise DatasetError("--track, --dance-type and --name describe a new dance: give them with --new")
        if len(a.dance_file) != 2:
            raise DatasetError("import-steps DS DANCE FILE (or DS --new --track TRACK --dance-type T FILE)")
        a.dance, a.file = a.dance_file
    ds = Dataset.open(a.ds)
    got = _segments(a.file, (".txt", ".csv", ".svl", ".eaf"))
    segs = got.steps if hasattr(got, "steps") else got
    with acting_as(ds, a.as_account, "import steps") as session:
        who: str | None
        actor: object  # a signed-in session, or the origin written in its place (authorize takes either)
        if session is not None:  # the account's own draft
            if a.annotator and a.annotator.strip() != session.account.name:
                raise DatasetError(f"--annotator {a.annotator!r} and --as {session.account.name!r}: give one")
            who, actor = session.account.name, session
        else:  # no accounts: the name given, recorded as an import from the file's tool
            who = a.annotator or a.as_account or getattr(got, "annotator", None)
            actor = "import:" + IMPORT_ORIGINS[Path(a.file).suffix.lower()]
        if not who:
            raise DatasetError(f"{a.file}: say who edited the steps: --annotator NAME")
        who = clean_name(who, a.file)
        if a.new:
            made = import_new_dance(
                ds, a.track, a.dance_type, segs, who, a.file, name=a.name, actor=actor, allow_unknown=a.allow_unknown
            )
        else:
            done = import_steps(ds, a.dance, segs, who, a.file, actor=actor, allow_unknown=a.allow_unknown)
    if a.new:
        n_beats = sum(s.n_beats for s in made.specs)
        print(
            f"{made.choreography_id}: a new draft dance '{made.name}' of {a.track} by {who}, {len(made.specs)} steps "
            f"({n_beats} beats) from grid beat {made.start_beat} of the {made.which_grid} grid, from {a.file}"
        )
        _warn_unknown(made.unknown)
        return 0
    specs = done.specs
    print(
        f"{a.dance}: revision {done.revision} by {who}, {len(specs)} steps ({sum(s.n_beats for s in specs)} beats) "
        f"from {a.file}"
    )
    for note in done.notes(a.dance):
        _warn(note)
    _warn_unknown(done.unknown)
    return 0


def _warn_unknown(unknown: list[str]) -> None:
    if unknown:
        _warn(
            f"kept {len(unknown)} label(s) the CAU library does not have ({', '.join(unknown[:10])}) in the draft; "
            "'choreo validate' reports them as ref.cau until they are fixed or added to the library"
        )


def cmd_export_labelstudio(a: argparse.Namespace) -> int:
    from choreo.dataset.choreography import latest
    from choreo.dataset.exchange import labelstudio as ls
    from choreo.dataset.exchange.apply import dance_on_grid
    from choreo.dataset.store import Dataset, atomic_write_bytes

    ds = Dataset.open(a.ds)
    t = ds.read_tables(["tracks", "choreographies", "caus"])
    ch = latest(t["choreographies"])
    wanted = [x for arg in a.dances or [] for x in arg.split(",") if x] or sorted(ch["choreography_id"])
    tracks = t["tracks"].set_index("track_id")
    tasks, types, skipped = [], set(), []
    for cid in wanted:
        try:
            d = dance_on_grid(ds, cid)
        except DatasetError as exc:
            if a.dances:
                raise
            skipped.append(f"{cid} ({exc})")
            continue
        tr = tracks.loc[d.track_id]
        data = {
            "audio": a.audio_prefix + str(tr["path"]),
            "title": f"{d.name} ({tr['title']})",
            "track_id": d.track_id,
            "choreography_id": d.choreography_id,
            "revision": d.revision,
            "dance_type": d.dance_type,
            "grid": d.which_grid,
        }
        tasks.append(ls.task(data, d.segments(), f"{d.name} revision {d.revision} by {d.annotator}"))
        types.add(d.dance_type)
    caus = t["caus"]
    names = sorted(caus[caus["dance_type"].isin(sorted(types)) | caus["cau"].isin(["NIL", "HOLD", "START"])]["cau"])
    out = Path(a.output)
    atomic_write_bytes(out / "tasks.json", (json.dumps(tasks, indent=2) + "\n").encode("utf-8"))
    atomic_write_bytes(out / "config.xml", ls.labeling_config(names).encode("utf-8"))
    print(
        f"wrote {len(tasks)} tasks to {out / 'tasks.json'} and the labelling config ({len(names)} labels) to "
        f"{out / 'config.xml'}"
    )
    for s in skipped:
        _warn(f"skipped {s}")
    return 0


def cmd_import_labelstudio(a: argparse.Namespace) -> int:
    from choreo.dataset.exchange.apply import import_label_studio
    from choreo.dataset.exchange.checks import clean_name
    from choreo.dataset.exchange.labelstudio import read_export
    from choreo.dataset.store import Dataset

    users = {}
    for u in a.user or []:
        if "=" not in u:
            raise DatasetError(f"--user expects ID=NAME, got {u!r}")
        k, v = u.split("=", 1)
        users[k.strip()] = clean_name(v, f"--user {k.strip()}")
    ds = Dataset.open(a.ds)
    completed = read_export(_read_text(a.file, "Label Studio export"), a.file, users)
    if a.new and not (a.track and a.dance_type):
        raise DatasetError("--new needs --track TRACK and --dance-type T: the track the outside tasks annotate")
    if (a.track or a.dance_type) and not a.new:
        raise DatasetError("--track and --dance-type are for tasks made outside: give them with --new")
    rep = import_label_studio(
        ds,
        completed,
        a.file,
        allow_unknown=a.allow_unknown,
        new_track=a.track if a.new else None,
        new_type=a.dance_type if a.new else None,
    )
    for cid, rev, who in rep.imported:
        print(f"{cid}: revision {rev} by {who}")
    print(f"{len(rep.imported)} annotations imported, {len(rep.skipped)} already imported")
    for note in rep.notes:
        _warn(note)
    _warn_unknown(rep.unknown)
    return 0


ALLOW_UNKNOWN_HELP = (
    "keep labels the dance type's CAU library does not have in the draft (validate reports them as ref.cau); "
    "without it such a file is refused, the labels named"
)


def register(sub) -> None:
    s = sub.add_parser(
        "export-beats",
        help="write a track's beat grid as Audacity labels (.txt), a Sonic Visualiser layer (.csv, .svl) or JAMS "
        "(.jams)",
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("track", help="track id, e.g. W-12")
    s.add_argument("-o", "--output", required=True, help="FILE.txt | FILE.csv | FILE.svl | FILE.jams")
    s.add_argument(
        "--grid",
        choices=("auto", "detected", "corrected"),
        default="auto",
        help="which grid (auto: corrected if there is one, else detected; JAMS: every grid there is)",
    )
    s.set_defaults(func=cmd_export_beats)

    s = sub.add_parser(
        "import-beats", help="store beats from a .txt, .csv, .svl, .jams or .eaf file as the track's corrected grid"
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("track", help="track id, e.g. W-12")
    s.add_argument("file", help="the beats: .txt (Audacity labels), .csv, .svl (Sonic Visualiser), .jams or .eaf")
    s.set_defaults(func=cmd_import_beats)

    s = sub.add_parser(
        "export-steps",
        help="write a dance's steps as labels (.txt, .csv, .svl) or ELAN (.eaf, with a beats tier and the media "
        "linked)",
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("dance", help="choreography_id or name")
    s.add_argument("-o", "--output", required=True)
    s.set_defaults(func=cmd_export_steps)

    s = sub.add_parser(
        "import-steps",
        help="append the steps of a .txt, .csv, .svl or .eaf file as a draft revision of a dance, or (--new) create "
        "a new draft dance from them",
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument(
        "dance_file",
        nargs="+",
        metavar="[DANCE] FILE",
        help="the dance (choreography_id or name; none with --new) and the steps: .txt, .csv, .svl or .eaf (ELAN)",
    )
    s.add_argument(
        "--new",
        action="store_true",
        help="create a new draft dance of --track from the file (DS --new --track TRACK --dance-type T FILE)",
    )
    s.add_argument("--track", help="with --new: the track the dance is for (added first with track-add)")
    s.add_argument("--dance-type", help="with --new: the dance type, the track's (its CAUs are the labels allowed)")
    s.add_argument("--name", help="with --new: the dance's name (default: its choreography_id)")
    s.add_argument("--annotator", help="who edited them (an .eaf's tier annotator by default)")
    s.add_argument(
        "--as",
        dest="as_account",
        metavar="ACCOUNT",
        help="the account whose draft it is (needed where the dataset has accounts; password asked, or read from "
        "stdin)",
    )
    s.add_argument("--allow-unknown", action="store_true", help=ALLOW_UNKNOWN_HELP)
    s.set_defaults(func=cmd_import_steps)

    s = sub.add_parser(
        "export-labelstudio",
        help="write Label Studio tasks (tasks.json) with the dances as pre-annotations, and the labelling config",
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("-o", "--output", required=True, help="directory for tasks.json and config.xml")
    s.add_argument(
        "--dances",
        action="append",
        help="choreography ids (comma-separated or repeated); default: every dance on a grid",
    )
    s.add_argument(
        "--audio-prefix",
        default="/data/local-files/?d=",
        help="prefix of the audio's dataset-relative path in each task (default: Label Studio's local file serving, "
        "its document root at the dataset folder)",
    )
    s.set_defaults(func=cmd_export_labelstudio)

    s = sub.add_parser(
        "import-labelstudio",
        help="import the completed annotations of a Label Studio JSON export as revisions by their annotators",
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("file", help="the JSON export of a Label Studio project")
    s.add_argument(
        "--user",
        action="append",
        metavar="ID=NAME",
        help="name of a Label Studio user id the export gives without a name",
    )
    s.add_argument("--allow-unknown", action="store_true", help=ALLOW_UNKNOWN_HELP)
    s.add_argument(
        "--new",
        action="store_true",
        help="tasks made outside (audio only, no data.choreography_id) become new draft dances of --track, one per "
        "completed annotation",
    )
    s.add_argument("--track", help="with --new: the track the outside tasks annotate (added first with track-add)")
    s.add_argument("--dance-type", help="with --new: the track's dance type (its CAUs are the labels allowed)")
    s.set_defaults(func=cmd_import_labelstudio)
