"""A music-blind n-gram model of CAU sequences per dance type: the floor that shows what the music adds.

One interpolated Kneser-Ney language model per dance type (``nltk.lm``, order 4 by
default: lower orders take over where a longer context was never seen), over the
steps of a dance followed by ``EOD``. Its start is the type's most common start
beat in training: it never looks at the music. As the floor it is trained on every
annotated dance outside the held-out tracks (validation tracks and dances without audio
too); inside ChoreoNet's fusion it sees the training tracks only, since the fusion
weight is chosen on the validation tracks.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np
from nltk.lm import KneserNeyInterpolated
from nltk.lm.preprocessing import padded_everygram_pipeline

from choreo.baselines.cau.data import EOD, Dance


@dataclass
class NgramConfig:
    order: int = 4
    discount: float = 0.1  # Kneser-Ney's absolute discount (nltk's default)

    def to_json(self) -> dict:
        return asdict(self)


class NgramModel:
    """Per-type language models; :meth:`logp` gives the next-token distribution over the vocabulary."""

    def __init__(self, cfg: NgramConfig, vocab_tokens: list[str]):
        self.cfg = cfg
        self.tokens = vocab_tokens
        self.lms: dict[str, KneserNeyInterpolated] = {}
        self.sequences: dict[str, list[list[str]]] = {}
        self.start_beat: dict[str, int] = {}
        self._cache: dict[tuple[str, tuple[str, ...]], np.ndarray] = {}

    def fit(self, dances: list[Dance]) -> "NgramModel":
        by_type: dict[str, list[list[str]]] = {}
        starts: dict[str, list[int]] = {}
        for d in dances:
            by_type.setdefault(d.dance_type, []).append(list(d.caus) + [EOD])
            if d.start_beat is not None:
                starts.setdefault(d.dance_type, []).append(int(d.start_beat))
        self.sequences = by_type
        self._cache.clear()
        self.start_beat = {dt: Counter(v).most_common(1)[0][0] for dt, v in starts.items()}
        for dt, seqs in by_type.items():
            train, vocab = padded_everygram_pipeline(self.cfg.order, seqs)
            lm = KneserNeyInterpolated(self.cfg.order, discount=self.cfg.discount)
            lm.fit(train, vocab)
            # nltk recounts continuations over every n-gram on each call; the counts are fixed once fitted,
            # so remember each answer (this makes a 4-minute dance's generation ~100x cheaper)
            lm.estimator._continuation_counts = lru_cache(maxsize=None)(lm.estimator._continuation_counts)
            self.lms[dt] = lm
        return self

    def logp(self, dance_type: str, history: list[str], allowed: np.ndarray) -> np.ndarray:
        """(V,) log-probabilities of the next token given the dance's steps so far (most recent last)."""
        ctx = tuple((["<s>"] * (self.cfg.order - 1) + list(history))[-(self.cfg.order - 1) :])
        p = np.where(allowed, self._probs(dance_type, ctx), 0.0)
        if p.sum() <= 0:
            p = allowed.astype(float)
        return np.where(allowed, np.log(np.maximum(p / p.sum(), 1e-300)), -np.inf)

    def _probs(self, dance_type: str, ctx: tuple[str, ...]) -> np.ndarray:
        """(V,) the LM's probability of every token after ``ctx``, cached: generation asks for the same contexts
        often."""
        key = (dance_type, ctx)
        if key not in self._cache:
            lm = self.lms.get(dance_type)
            p = np.zeros(len(self.tokens))
            if lm is not None:
                # tokens the type never used share the LM's unknown-word probability: score it once
                p[:] = lm.score("<UNK>", list(ctx))
                for i, t in enumerate(self.tokens):
                    if t in lm.vocab:
                        p[i] = lm.score(t, list(ctx))
            self._cache[key] = p
        return self._cache[key]

    def nll(self, dances: list[Dance], allowed_of) -> float:
        """Mean negative log-likelihood per token [nats] (steps and EOD)."""
        total, n = 0.0, 0
        idx = {t: i for i, t in enumerate(self.tokens)}
        for d in dances:
            seq = list(d.caus) + [EOD]
            for i, tok in enumerate(seq):
                total -= float(self.logp(d.dance_type, seq[:i], allowed_of(d.dance_type))[idx[tok]])
                n += 1
        return total / max(n, 1)

    def state(self) -> dict:
        """JSON-able: the training sequences and start beats (the models are refitted from them on loading)."""
        return {"sequences": self.sequences, "start_beat": self.start_beat}

    @classmethod
    def from_state(cls, cfg: NgramConfig, vocab_tokens: list[str], state: dict) -> "NgramModel":
        m = cls(cfg, vocab_tokens)
        seqs = {dt: [list(s) for s in v] for dt, v in state["sequences"].items()}
        fake = [
            Dance(
                name="",
                choreography_id="",
                revision=0,
                track_id="",
                dance_type=dt,
                caus=s[:-1],
                n_beats=[1] * (len(s) - 1),
                start_beat=None,
                start_s=0.0,
            )
            for dt, v in seqs.items()
            for s in v
        ]
        m.fit(fake)
        m.start_beat = {k: int(v) for k, v in state["start_beat"].items()}
        return m
