"""Where a dance starts, how long it lasts and how often it repeats itself: priors per dance type from a run's
training dances, for free generation (:mod:`choreo.baselines.cau.generate`).

The priors come from the run's n-gram (the model of an n-gram run, the fusion grammar of a neural one), which
holds its training dances' steps and the type's most common start beat, so every run carries them and ``predict``
needs nothing besides the run folder:

* **start**: a Laplace density over grid beats around the type's most common start in training,
  ``log p(s) = -|s - s0| / START_SCALE_BEATS`` (normalised over the candidates);
* **length**: the training dances' lengths per type [grid beats, each step its CAU's usual beats], as a kernel
  density over the log length (:func:`choreo.baselines.cau.choreonet.length_log_prior`, the end head's own prior);
  grid beats, as the experts count them: a type whose dances outlast the detected grid (the release's Tangos step
  two dance beats to one detected beat) may outlast it too;
* **repeats**: the most times one ``REPEAT_ORDER``-gram of steps occurs within one training dance of the type.

How decoding uses them (:class:`TimingSettings`): the start is the argmax (or a draw) of the start head's logits
plus ``start_weight`` times the start prior; the end of a free dance, the argmax of the end head's logits plus
``end_weight`` times the length prior of the beats since the start (the n-gram, which has no heads, takes the
priors' argmax: the type's usual start and length, and then fills that span instead of ending by ``EOD``); with
``limit_repeats`` a step that would make a ``REPEAT_ORDER``-gram occur more often than in any training dance of
the type is not chosen (unless nothing else is allowed).

Grid beats as in :mod:`choreo.baselines.cau.generate`: a dance at ``s`` lasting ``L`` beats fills ``[s, s + L)``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from choreo.baselines.cau.choreonet import length_log_prior
from choreo.baselines.cau.data import EOD, Vocabulary
from choreo.baselines.cau.ngram import NgramModel
from choreo.dataset.records import DANCE_TYPES

START_SCALE_BEATS = 4.0  # the start prior's Laplace scale [beats]: an expert's start is a bar or so from the usual
REPEAT_ORDER = 4  # the n-gram order whose repeats are limited (the order BLEU-4 and the distinct 4-gram share read)
MAX_LENGTH_BEATS = 1024  # lengths the prior scores: 0..MAX_LENGTH_BEATS-1 [grid beats]


@dataclass(frozen=True, kw_only=True)
class TimingSettings:
    """How free generation weighs the priors against the model's start and end heads (0: the heads alone)."""

    start_weight: float = 0.0
    end_weight: float = 0.0
    limit_repeats: bool = False

    def describe(self) -> str:
        """The settings as a draft's comment records them."""
        return f"timing prior start {self.start_weight:g} end {self.end_weight:g}" + (
            f", no {REPEAT_ORDER}-gram repeated more than in training" if self.limit_repeats else ""
        )


# What predict, synthesize and the annotator's draft decode with: the median of the weights chosen on each fold's
# validation tracks of the release's 5-fold runs, the folds' majority on the limit (benchmarks/results_timing.py,
# RESULTS.md; the held-out dances made no choice). The start prior lost to the start head on 3 of 5 folds' validation
# tracks, hence weight 0; the length prior and the limit won on 4 of 5.
DEFAULT_TIMING = TimingSettings(start_weight=0.0, end_weight=8.0, limit_repeats=True)
NO_TIMING = TimingSettings()  # the paper's free generation: the heads alone


@dataclass(frozen=True, kw_only=True)
class TimingPrior:
    """The priors of one run, per dance type."""

    start_beat: dict[str, int]  # type -> most common start beat of its training dances [grid beat]
    lengths_beats: dict[str, list[int]]  # type -> each training dance's length [grid beats]
    max_repeats: dict[str, int]  # type -> most times one REPEAT_ORDER-gram occurs in one training dance

    @classmethod
    def from_ngram(cls, ngram: NgramModel, vocab: Vocabulary) -> "TimingPrior":
        """The priors of the dances ``ngram`` was fitted on (steps counted at their CAU's usual beats)."""
        lengths, repeats = {}, {}
        for dt, seqs in ngram.sequences.items():
            steps = [[t for t in s if t != EOD] for s in seqs]
            lengths[dt] = [int(sum(max(1, vocab.beats.get(t, 1)) for t in s)) for s in steps if s]
            repeats[dt] = max((most_repeats(s) for s in steps), default=1)
        return cls(start_beat=dict(ngram.start_beat), lengths_beats=lengths, max_repeats=repeats)

    def start_logp(self, dance_type: str, n: int) -> np.ndarray:
        """(n,) log prior of starting on grid beat 0..n-1 (uniform for a type without training starts)."""
        if n < 1:
            return np.zeros(0)
        if dance_type not in self.start_beat:
            return np.full(n, -np.log(n))
        z = -np.abs(np.arange(n) - self.start_beat[dance_type]) / START_SCALE_BEATS
        return z - (z.max() + np.log(np.exp(z - z.max()).sum()))

    def length_logp(self, dance_type: str, n: int) -> np.ndarray:
        """(n,) log prior of lasting 0..n-1 grid beats (0 is never a length: -inf)."""
        table = length_log_prior(self.lengths_beats, max(n, 2)).astype(np.float64)
        return table[list(DANCE_TYPES).index(dance_type), :n]

    def longest_beats(self, dance_type: str) -> int:
        """The length past which the prior has no support worth scoring: twice the longest training dance."""
        return min(MAX_LENGTH_BEATS, 2 * max(self.lengths_beats.get(dance_type) or [MAX_LENGTH_BEATS // 2]))

    def repeat_limit(self, dance_type: str) -> int:
        """How many times one REPEAT_ORDER-gram may occur in a dance of the type (1: never repeated)."""
        return max(1, self.max_repeats.get(dance_type, 1))


def most_repeats(steps: list[str], n: int = REPEAT_ORDER) -> int:
    """The most times one n-gram occurs in ``steps`` (0 for fewer than n steps)."""
    grams = Counter(tuple(steps[i : i + n]) for i in range(len(steps) - n + 1))
    return max(grams.values(), default=0)


def repeat_blocked(history: list[str], tokens: list[str], limit: int, n: int = REPEAT_ORDER) -> np.ndarray:
    """(len(tokens),) True where appending the token to ``history`` makes its n-gram occur more than ``limit``
    times."""
    if len(history) < n - 1:
        return np.zeros(len(tokens), bool)
    tail = tuple(history[len(history) - n + 1 :]) if n > 1 else ()
    grams = Counter(tuple(history[i : i + n]) for i in range(len(history) - n + 1))
    return np.array([grams.get(tail + (t,), 0) >= limit for t in tokens])
