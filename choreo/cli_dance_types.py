"""``choreo dance-type``: declare a dataset's dance types beyond the release's, and list them."""

from __future__ import annotations

import argparse
import json

from choreo.dataset.store import DatasetError


def _tempo(v: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in v.split(":"))
    except ValueError:
        raise DatasetError(f"--tempo expects MIN:MAX in bpm (e.g. 80:130), got {v!r}") from None
    return lo, hi


def cmd_add(a: argparse.Namespace) -> int:
    from choreo.dataset.records import DanceType
    from choreo.dataset.store import Dataset

    lo, hi = _tempo(a.tempo)
    ds = Dataset.open(a.ds)
    t = DanceType(code=a.code, name=a.name, beats_per_bar=a.beats_per_bar, min_bpm=lo, max_bpm=hi)
    m = ds.declare_dance_type(t)
    print(
        f"declared dance type {t.code} ({t.name}): {t.beats_per_bar} beats per bar, {t.min_bpm:g} to {t.max_bpm:g} "
        "bpm; "
        f"dataset revision {m.revision}"
    )
    return 0


def cmd_list(a: argparse.Namespace) -> int:
    from choreo.dataset.music.pipeline import DEFAULT_BEATS_PER_BAR, FALLBACK_TEMPO_BPM
    from choreo.dataset.records import DANCE_TYPES
    from choreo.dataset.store import Dataset

    declared = Dataset.open(a.ds).manifest().dance_types
    rows = [
        {
            "code": k,
            "name": v,
            "beats_per_bar": DEFAULT_BEATS_PER_BAR[k],
            "min_bpm": FALLBACK_TEMPO_BPM[k][0],
            "max_bpm": FALLBACK_TEMPO_BPM[k][1],
            "source": "release",
        }
        for k, v in DANCE_TYPES.items()
    ]
    rows += [{**d.to_json(), "source": "declared"} for d in declared]
    if a.format == "json":
        print(json.dumps(rows, indent=2))
        return 0
    # The release types' tempo is the fallback range: 'choreo features' prefers the annotations' median.
    for r in rows:
        print(
            f"{r['code']:<8} {r['name']:<20} {r['beats_per_bar']:>2} beats/bar  {r['min_bpm']:g}-{r['max_bpm']:g} bpm "
            f" {r['source']}"
        )
    return 0


def register(sub) -> None:
    s = sub.add_parser("dance-type", help="declare dance types beyond the release's C, R, T, W, or list them")
    ops = s.add_subparsers(dest="op", required=True)
    o = ops.add_parser("add", help="declare a dance type in the manifest (a commit)")
    o.add_argument("ds", help="the dataset directory")
    o.add_argument(
        "code", help="code used in the tables' dance_type columns: a letter, then up to 15 letters or digits (e.g. gBR)"
    )
    o.add_argument("--name", required=True, help="its name, e.g. 'Break'")
    o.add_argument("--beats-per-bar", type=int, required=True, help="beats per bar for the downbeat tracker (2 to 16)")
    o.add_argument(
        "--tempo", required=True, metavar="MIN:MAX", help="tempo range [bpm] the beat tracker searches, e.g. 80:130"
    )
    o.set_defaults(func=cmd_add)
    o = ops.add_parser("list", help="the dance types the dataset may use")
    o.add_argument("ds", help="the dataset directory")
    o.add_argument("--format", choices=("text", "json"), default="text")
    o.set_defaults(func=cmd_list)
