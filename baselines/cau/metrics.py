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

Significance: :func:`paired_bootstrap` resamples dances (sacrebleu's paired bootstrap draws) over per-dance
statistics (:func:`bleu_statistics`, or correct/total counts), giving percentile 95 % intervals of two systems'
scores and of their difference. Timing and repetition: end error, :func:`edit_distance` (Levenshtein over tokens)
and :func:`edit_rate`, :func:`distinct_ngram_share`, :func:`longest_loop`, and :func:`bar_phase_distance` between
the bar positions of generated and expert onsets.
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


# -- significance: paired bootstrap over dances ---------------------------------------------------------------------

BOOTSTRAP_RESAMPLES = 1000


def _bleu4() -> BLEU:
    return BLEU(tokenize="none", max_ngram_order=4, smooth_method="exp")


def bleu4_signature() -> str:
    """sacrebleu's signature of the BLEU-4 that :func:`bleu_statistics` counts for (one reference per dance)."""
    metric = _bleu4()
    metric.corpus_score(["x"], [["x"]])  # the signature knows the number of references only after a scoring
    return str(metric.get_signature())


def bleu_statistics(hypotheses: list[list[str]], references: list[list[str]]) -> np.ndarray:
    """(n_dances, 10) sacrebleu's sufficient statistics of BLEU-4 per dance (hypothesis and reference length,
    matched and total 1..4-grams), the settings of :func:`bleu_scores`. Summed over any set of dances they give
    that set's corpus BLEU-4 (:func:`bleu_from_statistics`), which is what a bootstrap over dances resamples."""
    if len(hypotheses) != len(references):
        raise ValueError(f"{len(hypotheses)} hypotheses but {len(references)} references; they must pair up")
    if not hypotheses:
        raise ValueError("no sequences to score")
    stats = _bleu4()._extract_corpus_statistics([" ".join(h) for h in hypotheses], [[" ".join(r) for r in references]])
    return np.asarray(stats, dtype=np.int64)


def bleu_from_statistics(summed: np.ndarray) -> float:
    """Corpus BLEU-4 on 0..1 from summed :func:`bleu_statistics` (10,)."""
    return _bleu4()._compute_score_from_stats(summed).score / 100.0


def accuracy_from_statistics(summed: np.ndarray) -> float:
    """Share correct from summed (correct, total) per-dance counts (2,)."""
    return float(summed[0] / summed[1]) if summed[1] else float("nan")


@dataclass(frozen=True)
class Paired:
    """A score of system A, of system B, A - B, and their paired bootstrap 95 % intervals (percentile)."""

    a: float
    b: float
    diff: float
    a_ci95: tuple[float, float]
    b_ci95: tuple[float, float]
    diff_ci95: tuple[float, float]
    n_dances: int

    def row(self) -> dict:
        return {
            "a": self.a,
            "b": self.b,
            "diff": self.diff,
            "a_ci95": list(self.a_ci95),
            "b_ci95": list(self.b_ci95),
            "diff_ci95": list(self.diff_ci95),
            "n_dances": self.n_dances,
        }


def paired_bootstrap(
    stats_a: np.ndarray,
    stats_b: np.ndarray,
    score=bleu_from_statistics,
    n_resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = 0,
) -> Paired:
    """Paired bootstrap over dances: A and B scored on the same resampled dances.

    ``stats_a``, ``stats_b``: (n_dances, S) per-dance statistics of the two systems on the same dances, in the same
    order (e.g. :func:`bleu_statistics`); ``score`` turns a (S,) sum into the corpus score. The resampling is
    sacrebleu's paired bootstrap (``significance._paired_bs_test``: ``numpy.random.default_rng(seed).choice(n, (
    n_resamples, n))``, statistics summed per resample), and the interval of each score and of A - B is the
    2.5th to 97.5th percentile of the resampled values.
    """
    a, b = np.asarray(stats_a), np.asarray(stats_b)
    if a.shape != b.shape or a.ndim != 2:
        raise ValueError(f"paired statistics must be (dances, S) of one shape, got {a.shape} and {b.shape}")
    if len(a) == 0:
        raise ValueError("no dances to resample")
    if n_resamples < 1:
        raise ValueError(f"the bootstrap needs at least 1 resample, not {n_resamples}")
    idx = np.random.default_rng(seed).choice(len(a), size=(n_resamples, len(a)), replace=True)  # (R, n)
    ra = np.array([score(s) for s in a[idx].sum(1)])  # (R,)
    rb = np.array([score(s) for s in b[idx].sum(1)])

    def ci(v: np.ndarray) -> tuple[float, float]:
        lo, hi = np.percentile(v, [2.5, 97.5])
        return float(lo), float(hi)

    sa, sb = score(a.sum(0)), score(b.sum(0))
    return Paired(sa, sb, sa - sb, ci(ra), ci(rb), ci(ra - rb), len(a))


# -- timing and repetition ------------------------------------------------------------------------------------------


def end_error_beats(hyp_end: list[int], ref_end: list[int]) -> float:
    """Median |generated end beat - expert's end beat| [beats] (end: the beat after the last step, exclusive)."""
    return start_error_beats(hyp_end, ref_end)


def edit_distance(a: list[str], b: list[str]) -> int:
    """Levenshtein distance between two token sequences (insertions, deletions, substitutions; each costs 1)."""
    prev = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        cur = [i]
        for j, y in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (x != y)))
        prev = cur
    return prev[-1]


def edit_rate(hypotheses: list[list[str]], references: list[list[str]]) -> float:
    """Corpus edit rate: summed :func:`edit_distance` / summed reference length (as WER; 0 = equal, can pass 1)."""
    total = sum(len(r) for r in references)
    return sum(edit_distance(h, r) for h, r in zip(hypotheses, references)) / total if total else float("nan")


def distinct_ngram_share(seq: list[str], n: int = 4) -> float:
    """Distinct n-grams / n-grams of ``seq`` (1 = no n-gram repeats; nan when shorter than n)."""
    grams = [tuple(seq[i : i + n]) for i in range(len(seq) - n + 1)]
    return len(set(grams)) / len(grams) if grams else float("nan")


def longest_loop(seq: list[str], max_period: int = 8) -> int:
    """Steps in the longest stretch that repeats one cycle of 1..``max_period`` steps at least twice in a row
    (``A B A B A`` = 5, period 2); 0 when no cycle repeats."""
    best = 0
    for p in range(1, max_period + 1):
        run = 0  # steps t with seq[t] == seq[t - p], in a row
        for t in range(p, len(seq)):
            run = run + 1 if seq[t] == seq[t - p] else 0
            if run >= p:
                best = max(best, run + p)
    return best


def bar_phase_histogram(phases: list[int], beats_per_bar: int) -> np.ndarray:
    """(beats_per_bar,) share of onsets on each bar position (0 = downbeat)."""
    if beats_per_bar < 1:
        raise ValueError(f"beats_per_bar must be 1 or more, not {beats_per_bar}")
    h = np.bincount(np.asarray(phases, dtype=np.int64) % beats_per_bar, minlength=beats_per_bar).astype(float)
    return h / h.sum() if h.sum() else h


def bar_phase_distance(hyp_phases: list[int], ref_phases: list[int], beats_per_bar: int) -> float:
    """Total variation distance between the bar-position histograms of two sets of onsets: 0 = the generated
    steps start on the bar's beats as often as the expert's, 1 = never on a bar position the expert uses."""
    if not hyp_phases or not ref_phases:
        return float("nan")
    a, b = bar_phase_histogram(hyp_phases, beats_per_bar), bar_phase_histogram(ref_phases, beats_per_bar)
    return float(0.5 * np.abs(a - b).sum())
