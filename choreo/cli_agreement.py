"""``choreo agreement``: how far annotators agree on the tracks several of them choreographed."""

from __future__ import annotations

import argparse
import json


def cmd_agreement(a: argparse.Namespace) -> int:
    from choreo.dataset.agreement import agreement
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    tracks = [t for arg in a.tracks or [] for t in arg.split(",") if t] or None
    rep = agreement(ds.read_tables(["choreographies", "steps"]), tracks, include_models=a.include_models)
    print(json.dumps(rep.as_dict(), indent=2) if a.format == "json" else rep.as_text())
    return 0


def register(sub) -> None:
    s = sub.add_parser(
        "agreement", help="agreement between annotators of the same track: BLEU and beats with the same CAU"
    )
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("--tracks", nargs="*", help="only these tracks (comma or space separated)")
    s.add_argument("--format", choices=("text", "json"), default="text")
    s.add_argument(
        "--include-models", action="store_true", help="count model drafts (annotator 'model:...') as annotators"
    )
    s.set_defaults(func=cmd_agreement)
