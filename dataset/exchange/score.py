"""How well a detected beat grid matches the corrected one, with mir_eval's beat metrics.

The corrected grid is the reference, the detected grid the estimate. Both are trimmed as
mir_eval does by default (beats before 5 s are dropped: trackers settle in), then scored:
F-measure (a beat counts when within ±70 ms), CMLt (correct metrical level, total: share of
beats in continuous runs at the reference's tempo and phase) and AMLt (any metrical level:
double, half or off-beat runs count too).
"""

from __future__ import annotations

from dataclasses import dataclass

import mir_eval
import numpy as np

from choreo.dataset.store import DatasetError

MIN_BEAT_TIME_S = 5.0  # mir_eval.beat.trim_beats' default
F_MEASURE_WINDOW_S = 0.07  # mir_eval.beat.f_measure's default


@dataclass(frozen=True)
class BeatScore:
    f_measure: float
    cmlt: float
    amlt: float
    n_reference: int  # beats scored after trimming
    n_estimated: int

    @property
    def signature(self) -> str:
        return (
            f"mir_eval {mir_eval.__version__}, reference=corrected, estimate=detected, beats before "
            f"{MIN_BEAT_TIME_S:g} s trimmed, "
            f"F-measure window ±{F_MEASURE_WINDOW_S * 1000:.0f} ms"
        )

    def as_dict(self) -> dict:
        return {
            "f_measure": self.f_measure,
            "cmlt": self.cmlt,
            "amlt": self.amlt,
            "n_reference": self.n_reference,
            "n_estimated": self.n_estimated,
            "signature": self.signature,
        }

    def as_text(self) -> str:
        return (
            f"F-measure {self.f_measure:.3f}  CMLt {self.cmlt:.3f}  AMLt {self.amlt:.3f}  "
            f"({self.n_estimated} detected against {self.n_reference} corrected beats; {self.signature})"
        )


def score_beats(reference_s: np.ndarray, estimated_s: np.ndarray, source: str) -> BeatScore:
    """Score ``estimated_s`` against ``reference_s`` (beat times [s]); DatasetError when a grid has no beats after
    trimming."""
    ref = mir_eval.beat.trim_beats(np.asarray(reference_s, dtype=float), MIN_BEAT_TIME_S)
    est = mir_eval.beat.trim_beats(np.asarray(estimated_s, dtype=float), MIN_BEAT_TIME_S)
    for name, b in (("corrected", ref), ("detected", est)):
        if b.size < 2:
            raise DatasetError(
                f"{source}: the {name} grid has {b.size} beat(s) after {MIN_BEAT_TIME_S:g} s; scoring needs at least "
                "two"
            )
    f = mir_eval.beat.f_measure(ref, est, f_measure_threshold=F_MEASURE_WINDOW_S)
    _cmlc, cmlt, _amlc, amlt = mir_eval.beat.continuity(ref, est)
    return BeatScore(float(f), float(cmlt), float(amlt), int(ref.size), int(est.size))
