"""``choreo study``: listening-and-watching studies of synthesized dances: create, serve, report, import-ratings."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _krippendorff() -> None:
    try:
        import krippendorff  # noqa: F401
    except ModuleNotFoundError:
        from choreo.dataset.store import DatasetError

        raise DatasetError(
            "'choreo study report' needs krippendorff, which the [models] extra installs: pip install "
            "'choreo-toolkit[models]'"
        ) from None


def cmd_create(a: argparse.Namespace) -> int:
    from choreo.baselines.study.make import create_study, parse_systems

    systems = parse_systems([s for arg in a.systems for s in arg.split(",")], anchor=not a.no_anchor)
    width, _, height = a.size.partition("x")
    made = create_study(
        Path(a.ds),
        Path(a.output),
        [t for arg in a.songs for t in arg.split(",") if t],
        systems,
        seed=a.seed,
        fps=a.fps,
        size_px=(int(width), int(height)),
        span=a.span,
        strict=a.strict,
        log=(lambda m: print(m, file=sys.stderr, flush=True)) if a.verbose else None,
    )
    for note in made.notes + made.low_motion:
        print(f"warning: {note}", file=sys.stderr)
    s = made.study
    print(
        f"study {s.name}: {len(s.songs)} songs x {len(s.systems)} systems = {len(s.trials)} trials "
        f"(reference {s.reference}, anchor {s.anchor or 'none'}); dances in {made.motion_s:.1f} s, videos in "
        f"{made.render_s:.1f} s"
    )
    print(f"written to {made.folder}; rate with 'choreo study serve {made.folder}'")
    return 0


def cmd_serve(a: argparse.Namespace) -> int:
    from choreo.annotator.study_app import serve

    return serve(Path(a.study), port=a.port, address=a.address, headless=a.headless)


def cmd_report(a: argparse.Namespace) -> int:
    from choreo.baselines.study.io import read_ratings, read_study
    from choreo.baselines.study.report import study_report, write_report_html
    from choreo.baselines.study.stats import BootstrapSettings

    _krippendorff()
    study = read_study(Path(a.study), check_videos=False)
    ratings = read_ratings(Path(a.study), study)
    if not ratings:
        from choreo.baselines.study.io import StudyError

        raise StudyError(f"{a.study}: no ratings yet; rate with 'choreo study serve' or add them with import-ratings")
    rep = study_report(
        study, ratings, BootstrapSettings(n_resamples=a.resamples, seed=a.seed), exclude_flagged=a.exclude_flagged
    )
    print(json.dumps(rep.as_dict(), indent=2) if a.format == "json" else rep.as_text())
    if a.plot:
        print(f"plot: {write_report_html(rep, Path(a.plot))}", file=sys.stderr)
    return 0


def cmd_import_ratings(a: argparse.Namespace) -> int:
    from choreo.baselines.study.io import import_ratings, read_study

    study = read_study(Path(a.study), check_videos=False)
    n = import_ratings(Path(a.study), study, Path(a.csv))
    print(f"{n} ratings from {a.csv} added to {a.study}")
    return 0


def register(sub) -> None:
    s = sub.add_parser("study", help="listening-and-watching studies: create, serve, report, import-ratings")
    st = s.add_subparsers(dest="study_command", required=True)

    c = st.add_parser(
        "create",
        help="render one video per song and system (blinded) and write the study file",
        description="Exit 2 on an unknown track or system, a dataset without the dances or clips, or (--strict) a "
        "trial whose motion covers less than half of its song; nothing is written then.",
    )
    c.add_argument("ds", help="the dataset the songs, the expert dances and the clips come from")
    c.add_argument("-o", "--output", required=True, help="new folder for the study")
    c.add_argument("--songs", nargs="+", required=True, help="track ids (comma or space separated)")
    c.add_argument(
        "--systems",
        nargs="+",
        default=["expert"],
        help="expert, anchor, a CAU or Music2Quater run folder, NAME=RUN to name it, RUN:MOTION_RUN for inpainting "
        "at the junctions",
    )
    c.add_argument("--no-anchor", action="store_true", help="leave out the low anchor (random CAUs of the type)")
    c.add_argument("--seed", type=int, default=0, help="blinding, the raters' orders, the anchor and the models")
    c.add_argument("--fps", type=float, default=30.0, help="video frame rate [frames/s]")
    c.add_argument("--size", default="640x480", help="video size WIDTHxHEIGHT [px]")
    c.add_argument(
        "--span",
        choices=("expert", "free"),
        default="expert",
        help="where the models dance: over the expert dance's span of the song (default), or where they choose",
    )
    c.add_argument("--strict", action="store_true", help="refuse trials whose motion covers under half the song")
    c.add_argument("-v", "--verbose", action="store_true", help="say each dance and video as it is made")
    c.set_defaults(func=cmd_create)

    v = st.add_parser("serve", help="the rating page: raters give consent and rate each trial on three scales")
    v.add_argument("study", help="the study folder")
    v.add_argument("--port", type=int, default=8502)
    v.add_argument("--address", default="127.0.0.1", help="bind address (default: localhost only)")
    v.add_argument("--headless", action="store_true", help="do not open a browser")
    v.set_defaults(func=cmd_serve)

    r = st.add_parser("report", help="means with bootstrap intervals, differences, agreement, rater screening")
    r.add_argument("study", help="the study folder")
    r.add_argument("--format", choices=("text", "json"), default="text")
    r.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples")
    r.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    r.add_argument(
        "--exclude-flagged",
        action="store_true",
        help="leave out raters who scored the hidden reference below the low anchor (MUSHRA's post-screening)",
    )
    r.add_argument("--plot", help="also write the means with their intervals as a plotly HTML page here")
    r.set_defaults(func=cmd_report)

    i = st.add_parser(
        "import-ratings",
        help="add ratings collected elsewhere: a CSV with columns rater, trial, scale, score",
        description="Scales: matchness, naturalness, multimodality; scores 0-5. Exit 2 on an unknown trial or "
        "scale, a score outside 0-5 or a rating already given; nothing is added then.",
    )
    i.add_argument("study", help="the study folder")
    i.add_argument("csv", help="the CSV file")
    i.set_defaults(func=cmd_import_ratings)
