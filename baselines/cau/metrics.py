"""Scores of generated dances: corpus BLEU-1..4 with sacrebleu, and what a choreographer sees.

BLEU settings: ``tokenize="none"`` (CAU names such as ``C-1-3`` stay whole tokens;
sacrebleu's default tokenizer would split them), BLEU-n as sacrebleu's BLEU with
``max_ngram_order=n`` (geometric mean of 1..n-gram precisions, brevity penalty),
``smooth_method="exp"`` (sacrebleu's default), one reference per dance, tokens
joined by spaces, SOD/EOD left out. Scores are on 0..1. Two forms:

* *with waits*: the paper's sequences, a NIL per grid beat before the start kept
  on both sides (a long wait matched NIL for NIL scores high by itself);
* *steps only*: NILs left out on both sides: only the dance is compared.

Beside BLEU (:func:`dance_metrics`): the start error in beats (first step
against the expert's), the length ratio (generated beats / expert beats), the
share of dances with at least one CAU, and the share of generated steps whose CAU
belongs to the dance type.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sacrebleu.metrics import BLEU

from choreo.baselines.cau.data import NIL


def bleu_scores(
    hypotheses: list[list[str]], references: list[list[str]], max_order: int = 4
) -> tuple[dict[int, float], str]:
    """({n: corpus BLEU-n on 0..1}, sacrebleu signature of BLEU-4)."""
    if len(hypotheses) != len(references):
        raise ValueError(f"{len(hypotheses)} hypotheses but {len(references)} references; they must pair up")
    if not hypotheses:
        raise ValueError("no sequences to score")
    hyp = [" ".join(h) for h in hypotheses]
    ref = [[" ".join(r) for r in references]]
    out, sig = {}, ""
    for n in range(1, max_order + 1):
        metric = BLEU(tokenize="none", max_ngram_order=n, smooth_method="exp")
        out[n] = metric.corpus_score(hyp, ref).score / 100.0
        sig = str(metric.get_signature())
    return out, sig


def without_waits(seq: list[str]) -> list[str]:
    return [t for t in seq if t != NIL]


@dataclass(frozen=True)
class DanceOutcome:
    """One generated dance against its expert's, as the metrics need them."""

    dance_type: str
    hyp_with_waits: list[str]
    ref_with_waits: list[str]
    hyp_start_beat: int
    ref_start_beat: int
    hyp_beats: int  # beats the generated steps take
    ref_beats: int
    hyp_types: list[str | None]  # dance type of each generated step's token (None: shared, e.g. HOLD)


@dataclass
class Metrics:
    bleu_waits: dict[int, float]
    bleu_steps: dict[int, float]
    start_error_beats: float  # median |generated start - expert start|
    length_ratio: float  # median generated beats / expert beats
    nonempty_share: float  # dances with at least one CAU
    type_share: float  # generated steps whose CAU belongs to the dance type (or is a shared token)
    n_dances: int

    def row(self) -> dict[str, float]:
        return {
            **{f"bleu{n}_waits": v for n, v in self.bleu_waits.items()},
            **{f"bleu{n}_steps": v for n, v in self.bleu_steps.items()},
            "start_error_beats": self.start_error_beats,
            "length_ratio": self.length_ratio,
            "nonempty_share": self.nonempty_share,
            "type_share": self.type_share,
            "n_dances": self.n_dances,
        }


def seen_ngram_ceiling(
    references: list[list[str]], seen: list[list[str]], max_order: int = 4
) -> tuple[dict[int, float], float]:
    """What the training dances leave reachable: ({n: share of the references' n-grams found in ``seen``}, the
    BLEU-``max_order`` ceiling).

    A generated dance of the expert's length has as many n-grams as the reference,
    so where every n-gram it gets right also occurs in some training dance, its
    clipped n-gram precision is at most the reference's share of such n-grams.
    The ceiling is the geometric mean of those shares over 1..``max_order`` with
    the brevity penalty at 1 (corpus-level: counts summed over the references):
    BLEU no model reaches by recombining figure sequences it has seen. A model
    can pass it only by guessing n-grams that no training dance holds.
    """
    known: dict[int, set[tuple[str, ...]]] = {n: set() for n in range(1, max_order + 1)}
    for s in seen:
        for n in known:
            known[n].update(tuple(s[i : i + n]) for i in range(len(s) - n + 1))
    share = {}
    for n in known:
        grams = [tuple(r[i : i + n]) for r in references for i in range(len(r) - n + 1)]
        share[n] = sum(g in known[n] for g in grams) / len(grams) if grams else float("nan")
    logs = [np.log(share[n]) if share[n] > 0 else -np.inf for n in known]
    return share, float(np.exp(np.mean(logs)))


def start_error_beats(hyp_start: list[int], ref_start: list[int]) -> float:
    """Median absolute start error [beats]."""
    return float(np.median(np.abs(np.asarray(hyp_start) - np.asarray(ref_start)))) if hyp_start else float("nan")


def length_ratio(hyp_beats: list[int], ref_beats: list[int]) -> float:
    """Median of generated beats / expert beats."""
    r = np.asarray(hyp_beats, float) / np.maximum(np.asarray(ref_beats, float), 1)
    return float(np.median(r)) if r.size else float("nan")


def nonempty_share(hyps: list[list[str]]) -> float:
    """Share of dances with at least one step that is not a wait."""
    return float(np.mean([bool(without_waits(h)) for h in hyps])) if hyps else float("nan")


def type_share(dance_types: list[str], step_types: list[list[str | None]]) -> float:
    """Share of generated steps whose token is the dance's type or shared by all types."""
    ok = [t is None or t == dt for dt, ts in zip(dance_types, step_types) for t in ts]
    return float(np.mean(ok)) if ok else float("nan")


def dance_metrics(outcomes: list[DanceOutcome]) -> tuple[Metrics, str]:
    """All metrics over a set of generated dances, and the BLEU signature."""
    bw, sig = bleu_scores([o.hyp_with_waits for o in outcomes], [o.ref_with_waits for o in outcomes])
    bs, _ = bleu_scores(
        [without_waits(o.hyp_with_waits) for o in outcomes], [without_waits(o.ref_with_waits) for o in outcomes]
    )
    return Metrics(
        bw,
        bs,
        start_error_beats([o.hyp_start_beat for o in outcomes], [o.ref_start_beat for o in outcomes]),
        length_ratio([o.hyp_beats for o in outcomes], [o.ref_beats for o in outcomes]),
        nonempty_share([o.hyp_with_waits for o in outcomes]),
        type_share([o.dance_type for o in outcomes], [o.hyp_types for o in outcomes]),
        len(outcomes),
    ), sig
