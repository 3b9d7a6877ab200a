"""Where dances start on their beat grids: the figures behind the ``align.start_*`` rule.

Needs a dataset with grids, e.g. the release with its detected grids:

    choreo import-choreonet ../shared/choreonet /tmp/ds && choreo features /tmp/ds
    python benchmarks/start_offsets.py /tmp/ds

Prints one row per current dance that has a grid (start, nearest grid beat, offset
from it, beats outside the grid, the budget fit, the class), the spread of
the offsets of starts inside the grid, the count per class and the validator's
``align.start_*`` findings per severity. The rule is in :mod:`choreo.dataset.music.align`.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np

from choreo.dataset.choreography import latest
from choreo.dataset.music.align import align_dance
from choreo.dataset.music.pipeline import load_grid
from choreo.dataset.store import Dataset, DatasetError
from choreo.dataset.validate import validate


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("ds", type=Path)
    a = ap.parse_args()
    ds = Dataset.open(a.ds)
    ch = latest(ds.read("choreographies"))
    steps = ds.read("steps").merge(ch[["choreography_id", "revision"]], on=["choreography_id", "revision"])
    budget = steps.groupby("choreography_id")["n_beats"].sum()
    rows = []
    for r in ch.sort_values("name").itertuples():
        try:
            grid_name, grid = load_grid(ds, r.track_id)
        except DatasetError:
            continue
        end_s = None if r.end_s != r.end_s else float(r.end_s)  # NaN check without pandas
        al = align_dance(float(r.start_s), end_s, int(budget.get(r.choreography_id, 0)), grid.times_s)
        rows.append((r.name, r.dance_type, grid_name, al))
    print(
        f"{'dance':<12} {'type':<4} {'grid':<9} {'start_s':>7} {'beat_s':>7} {'offset':>7} {'before':>6} {'need':>5} "
        f"{'grid':>5} {'fits':>5}  class"
    )
    for name, dt, grid_name, al in rows:
        beat_s = al.start_s - al.start_offset_s  # the nearest grid beat
        print(
            f"{name:<12} {dt:<4} {grid_name:<9} {al.start_s:7.2f} {beat_s:7.2f} {al.start_offset_beats:+7.2f} "
            f"{al.beats_outside_grid:6.2f} "
            f"{al.need_beats:5d} {al.grid_beats_in_span:5d} {str(al.budget_fits):>5}  {al.start_fit}"
        )
    inside = np.array([al.start_offset_beats for *_, al in rows if al.start_fit in ("on_beat", "between_beats")])
    edges = np.linspace(-0.5, 0.5, 11)
    hist, _ = np.histogram(np.clip(inside, -0.5, 0.5), bins=edges)
    print(
        f"\n{len(rows)} dances on a grid; {len(inside)} start inside it (or within half a beat of its ends); their "
        "offsets [beats]:"
    )
    print("  " + "  ".join(f"[{lo:+.1f},{hi:+.1f}) {n}" for lo, hi, n in zip(edges[:-1], edges[1:], hist)))
    out = [al for *_, al in rows if al.start_fit.startswith("outside")]
    at_zero = Counter(dt for _, dt, _, al in rows if al.start_fit.startswith("outside") and al.start_s == 0.0)
    if out:
        print(
            f"{len(out)} start more than half a beat outside the grid ({sum(at_zero.values())} at 0.0 s: "
            f"{dict(sorted(at_zero.items()))}), "
            f"{min(al.beats_outside_grid for al in out):.2f} to {max(al.beats_outside_grid for al in out):.2f} beats "
            "out"
        )
    print("classes: " + ", ".join(f"{k} {v}" for k, v in sorted(Counter(al.start_fit for *_, al in rows).items())))
    rep = validate(ds, check_files=False)
    per = Counter((f.code, f.severity) for f in rep.findings if f.code.startswith("align.start"))
    print(
        "validator: " + (", ".join(f"{c} {s} {n}" for (c, s), n in sorted(per.items())) or "no align.start_* findings")
    )


if __name__ == "__main__":
    main()
