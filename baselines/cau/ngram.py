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
        self.tables: dict[str, _KneserNeyTable] = {}
        self._columns: dict[str, np.ndarray] = {}  # type -> (V,) each vocabulary token's column in its table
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
            self.lms[dt] = lm
            self.tables[dt] = _KneserNeyTable(lm)
            self._columns[dt] = self.tables[dt].columns(self.tokens)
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
            table = self.tables.get(dance_type)
            p = np.zeros(len(self.tokens))
            if table is not None:
                # tokens the type never used share the LM's unknown-word probability
                p = table.distribution(ctx)[self._columns[dance_type]]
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


class _KneserNeyTable:
    """nltk's interpolated Kneser-Ney scores (``lm.score``) of every word at once, from the fitted counts.

    The same formulas as ``nltk.lm.KneserNeyInterpolated`` (highest order on raw counts, lower orders on
    continuation counts, the discount's mass passed down), with each context's counts as one vector: nltk
    scores a word at a time, walking its counters, and a bounded dance asks for the whole distribution after
    every candidate last step (tens of thousands of scores for one 4-minute dance). Tests hold it to
    ``lm.score``.
    """

    def __init__(self, lm: KneserNeyInterpolated):
        self.lm, self.order, self.discount = lm, lm.order, lm.estimator.discount
        self.words = sorted(set(lm.vocab) | {lm.vocab.unk_label})
        self.col = {w: i for i, w in enumerate(self.words)}
        W = len(self.words)
        # continuation counts of a context c: over the contexts u one word longer that end with c,
        # cont[c][w] = how many have followed by w, and cont_total[c] = their distinct continuations together
        self.cont: dict[tuple, np.ndarray] = {}
        self.cont_total: dict[tuple, float] = {}
        for n in range(2, self.order + 1):  # counts[n]: contexts of n - 1 words
            for u in lm.counts[n]:
                fd = lm.counts[n][u]
                c = tuple(u[1:])
                vec = self.cont.setdefault(c, np.zeros(W))
                seen = [self.col[w] for w, k in fd.items() if k > 0]
                vec[seen] += 1
                self.cont_total[c] = self.cont_total.get(c, 0.0) + len(seen)
        self._memo: dict[tuple, np.ndarray] = {}

    def columns(self, tokens: list[str]) -> np.ndarray:
        """(len(tokens),) column of each token (the unknown word's for tokens the LM never saw)."""
        unk = self.col[self.lm.vocab.unk_label]
        return np.array([self.col[t] if t in self.lm.vocab else unk for t in tokens])

    def distribution(self, context: tuple[str, ...]) -> np.ndarray:
        """(W,) ``lm.score(w, context)`` for every word w of ``self.words``."""
        ctx = tuple(self.lm.vocab.lookup(context))[-(self.order - 1) :] if self.order > 1 else ()
        return self._dist(ctx)

    def _dist(self, ctx: tuple) -> np.ndarray:
        if ctx in self._memo:
            return self._memo[ctx]
        if not ctx:
            out = self.cont.get((), np.zeros(len(self.words))) / max(self.cont_total.get((), 0.0), 1.0)
        else:
            fd = self.lm.counts[list(ctx)]
            if not fd:
                out = self._dist(ctx[1:])  # no data for this context: the shorter one alone (alpha 0, gamma 1)
            else:
                if len(ctx) + 1 == self.order:
                    num = np.zeros(len(self.words))
                    for w, k in fd.items():
                        num[self.col[w]] = k
                    total = float(fd.N())
                else:
                    num, total = self.cont[ctx], self.cont_total[ctx]
                n_plus = sum(1 for k in fd.values() if k > 0)
                alpha = np.maximum(num - self.discount, 0.0) / total
                gamma = self.discount * n_plus / total
                out = alpha + gamma * self._dist(ctx[1:])
        self._memo[ctx] = out
        return out
