"""A study's report: the statistics of :mod:`~choreo.baselines.study.stats` over its ratings, as text, JSON and a
plotly figure, with the paper's Table 1 beside them."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import pandas as pd

from choreo.baselines.study.design import PAPER_RATERS, PAPER_TABLE1, SCALES, Rating, Study
from choreo.baselines.study.stats import (
    SCREEN_SHARE,
    BootstrapSettings,
    Difference,
    MeanCI,
    RaterFlag,
    krippendorff_alpha,
    means_and_differences,
    rating_table,
    screen_raters,
)


@dataclass
class StudyReport:
    study: str
    settings: BootstrapSettings
    n_raters: int
    n_ratings: int
    n_trials: int
    trials: pd.DataFrame  # trial, song, system, blind, n_ratings
    means: list[MeanCI] = field(default_factory=list)
    differences: list[Difference] = field(default_factory=list)
    alpha: dict[str, float] = field(default_factory=dict)
    raters: list[RaterFlag] = field(default_factory=list)
    reference: str = ""
    anchor: str | None = None
    excluded: list[str] = field(default_factory=list)  # flagged raters left out of the figures (exclude_flagged)

    def as_dict(self) -> dict:
        def clean(x):
            return None if isinstance(x, float) and math.isnan(x) else x

        return {
            "study": self.study,
            "bootstrap": asdict(self.settings) | {"signature": self.settings.signature()},
            "n_raters": self.n_raters,
            "n_ratings": self.n_ratings,
            "n_trials": self.n_trials,
            "trials": self.trials.to_dict(orient="records"),
            "means": [{k: clean(v) for k, v in asdict(m).items()} for m in self.means],
            "differences": [{k: clean(v) for k, v in asdict(d).items()} for d in self.differences],
            "krippendorff_alpha_ordinal": {k: clean(v) for k, v in self.alpha.items()},
            "raters": [asdict(r) for r in self.raters],
            "excluded_raters": self.excluded,
            "screening": f"reference {self.reference!r} below anchor {self.anchor!r} in over {SCREEN_SHARE:.0%} of "
            "the song-and-scale pairs",
            "paper_table1": {"n_raters": PAPER_RATERS, "means": PAPER_TABLE1},
        }

    def as_text(self) -> str:
        lines = [
            f"study {self.study}: {self.n_ratings} ratings of {self.n_trials} trials by {self.n_raters} raters",
            "",
            "trials:",
            self.trials.to_string(index=False),
            "",
            f"means per system and scale, 95% intervals ({self.settings.signature()}):",
        ]
        systems = list(dict.fromkeys(m.system for m in self.means))
        head = f"{'system':<20}" + "".join(f"{s.label:>26}" for s in SCALES)
        lines.append(head)
        by = {(m.system, m.scale): m for m in self.means}
        for system in systems:
            cells = []
            for s in SCALES:
                m = by.get((system, s.name))
                cells.append(f"{m.mean:5.2f} [{m.lo:4.2f}, {m.hi:4.2f}] n={m.n_ratings:<3}" if m else "-")
            lines.append(f"{system:<20}" + "".join(f"{c:>26}" for c in cells))
        lines += ["", f"the paper's Table 1 ({PAPER_RATERS} participants, no intervals):"]
        for system, vals in PAPER_TABLE1.items():
            lines.append(f"{system:<24}" + "".join(f"{vals[s.name]:>22.2f}" for s in SCALES))
        lines += ["", "differences (first minus second), 95% intervals:"]
        for d in self.differences:
            sure = "" if d.lo <= 0 <= d.hi else "  (interval excludes 0)"
            lines.append(f"  {d.scale:<14} {d.system_a} - {d.system_b}: {d.diff:+.2f} [{d.lo:+.2f}, {d.hi:+.2f}]{sure}")
        lines += ["", "agreement, Krippendorff's alpha (ordinal, trials as units):"]
        for scale, a in self.alpha.items():
            lines.append(f"  {scale:<14} {'n/a (too few raters)' if math.isnan(a) else f'{a:.3f}'}")
        lines += [
            "",
            f"raters (flagged: reference {self.reference} below anchor {self.anchor} in over "
            f"{SCREEN_SHARE:.0%} of the pairs):",
        ]
        for r in self.raters:
            lines.append(f"  {r.rater:<20} {r.n_reversed} of {r.n_pairs} reversed{'  FLAGGED' if r.flagged else ''}")
        if self.excluded:
            lines.append(f"left out of every figure above: {', '.join(self.excluded)} (flagged)")
        return "\n".join(lines)


def study_report(
    study: Study,
    ratings: list[Rating],
    settings: BootstrapSettings = BootstrapSettings(),
    exclude_flagged: bool = False,
) -> StudyReport:
    """The report of ``ratings`` (see the module docstring); systems in the study's order.

    ``exclude_flagged``: leave the raters the screening flags out of the means, differences and agreement (MUSHRA's
    post-screening); the screening itself still lists every rater."""
    table = rating_table(study, ratings)
    flags = screen_raters(table, study.reference, study.anchor) if len(table) else []
    excluded = sorted(f.rater for f in flags if f.flagged) if exclude_flagged else []
    table = table[~table["rater"].isin(excluded)]
    systems = [s.system for s in study.systems]
    means, diffs = means_and_differences(table, settings, systems)
    counts = table.groupby("trial").size()
    trials = pd.DataFrame(
        [
            {
                "trial": t.trial,
                "song": t.song,
                "system": t.system,
                "blind": t.blind,
                "motion_share": t.motion_share,
                "n_ratings": int(counts.get(t.trial, 0)),
            }
            for t in study.trials
        ]
    )
    return StudyReport(
        study=study.name,
        settings=settings,
        n_raters=int(table["rater"].nunique()),
        n_ratings=len(table),
        n_trials=len(study.trials),
        trials=trials,
        means=means,
        differences=diffs,
        alpha=krippendorff_alpha(table) if len(table) else {},
        raters=flags,
        reference=study.reference,
        anchor=study.anchor,
        excluded=excluded,
    )


def report_figure(rep: StudyReport):
    """A plotly figure: per scale the systems' means with their intervals, the paper's Table 1 as open markers."""
    import plotly.graph_objects as go

    fig = go.Figure()
    labels = {s.name: s.label for s in SCALES}
    for system in dict.fromkeys(m.system for m in rep.means):
        ms = [m for m in rep.means if m.system == system]
        fig.add_trace(
            go.Scatter(
                x=[labels.get(m.scale, m.scale) for m in ms],
                y=[m.mean for m in ms],
                error_y={
                    "type": "data",
                    "symmetric": False,
                    "array": [m.hi - m.mean for m in ms],
                    "arrayminus": [m.mean - m.lo for m in ms],
                },
                mode="markers",
                marker={"size": 12},
                name=f"{system} (this study)",
            )
        )
    for system, vals in PAPER_TABLE1.items():
        fig.add_trace(
            go.Scatter(
                x=[s.label for s in SCALES],
                y=[vals[s.name] for s in SCALES],
                mode="markers",
                marker={"size": 10, "symbol": "circle-open"},
                name=f"{system} (paper, Table 1)",
            )
        )
    fig.update_layout(
        title=f"Study {rep.study}: mean ratings with 95% intervals<br><sup>{rep.n_raters} raters, "
        f"{rep.n_ratings} ratings; {rep.settings.signature()}</sup>",
        yaxis={"title": "rating (0-5)", "range": [0, 5.2]},
        scattermode="group",
        template="plotly_white",
        width=1000,
        height=520,
        legend={"orientation": "v"},
    )
    return fig


def write_report_html(rep: StudyReport, path: Path) -> Path:
    from choreo.dataset.store import atomic_write_bytes

    html = report_figure(rep).to_html(include_plotlyjs=True, full_html=True)
    atomic_write_bytes(Path(path), html.encode("utf-8"))
    return Path(path)
