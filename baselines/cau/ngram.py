"""A music-blind n-gram model of CAU sequences per dance type: the floor that shows what the music adds.

Interpolated (Jelinek-Mercer style) estimates over orders 1..n with add-k
smoothing at the unigram level, trained on the same token sequences as the
neural models (NIL waits, CAUs, EOD). It sees the beat grid only to stop at the
end of the music.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import asdict, dataclass

import numpy as np

from baselines.cau.data import sod


@dataclass
class NgramConfig:
    order: int = 3
    add_k: float = 0.1
    weights: tuple[float, ...] = (0.6, 0.3, 0.1)  # highest order first

    def to_json(self) -> dict:
        return asdict(self)


class NgramModel:
    def __init__(self, cfg: NgramConfig, vocab_tokens: list[str]):
        if len(cfg.weights) != cfg.order:
            raise ValueError(f"{cfg.order}-gram needs {cfg.order} weights, got {len(cfg.weights)}")
        self.cfg = cfg
        self.tokens = vocab_tokens
        self.index = {t: i for i, t in enumerate(vocab_tokens)}
        self.counts: dict[str, dict[tuple[str, ...], Counter]] = defaultdict(lambda: defaultdict(Counter))

    def fit(self, sequences: list[tuple[str, list[str]]]) -> "NgramModel":
        """``sequences``: (dance type, tokens ending in EOD)."""
        for dt, toks in sequences:
            hist = [sod(dt)] * (self.cfg.order - 1) + list(toks)
            for i in range(self.cfg.order - 1, len(hist)):
                for n in range(self.cfg.order):
                    ctx = tuple(hist[i - n:i]) if n else ()
                    self.counts[dt][ctx][hist[i]] += 1
        return self

    def probs(self, dance_type: str, history: list[str], allowed: np.ndarray) -> np.ndarray:
        """(V,) next-token distribution given the history (most recent last)."""
        hist = [sod(dance_type)] * (self.cfg.order - 1) + list(history)
        table = self.counts.get(dance_type, {})
        p = np.zeros(len(self.tokens))
        for w, n in zip(self.cfg.weights, range(self.cfg.order - 1, -1, -1)):
            ctx = tuple(hist[len(hist) - n:]) if n else ()
            c = table.get(ctx)
            q = np.full(len(self.tokens), self.cfg.add_k if n == 0 else 0.0)
            if c:
                for tok, k in c.items():
                    if tok in self.index:
                        q[self.index[tok]] += k
            q = q * allowed
            if q.sum() > 0:
                p += w * q / q.sum()
        p = p * allowed
        return p / p.sum() if p.sum() > 0 else allowed / allowed.sum()

    def nll(self, sequences: list[tuple[str, list[str]]], allowed_of) -> float:
        """Mean negative log-likelihood per token [nats]."""
        total, n = 0.0, 0
        for dt, toks in sequences:
            for i, tok in enumerate(toks):
                p = self.probs(dt, toks[:i], allowed_of(dt))[self.index[tok]]
                total -= float(np.log(max(p, 1e-12)))
                n += 1
        return total / max(n, 1)

    def state(self) -> dict:
        return {dt: {"\t".join(ctx): dict(c) for ctx, c in table.items()} for dt, table in self.counts.items()}

    @classmethod
    def from_state(cls, cfg: NgramConfig, vocab_tokens: list[str], state: dict) -> "NgramModel":
        m = cls(cfg, vocab_tokens)
        for dt, table in state.items():
            for ctx, c in table.items():
                m.counts[dt][tuple(ctx.split("\t")) if ctx else ()] = Counter(c)
        return m
