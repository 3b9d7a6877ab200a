"""Algorithm 1 of the paper: generate a CAU sequence for a piece of music.

Start at grid beat 0 with the dance type's ``SOD``; encode the music window at the current beat,
decode the next token among the dance type's, advance by its beats (NIL: one),
stop at ``EOD`` or when the music's beats run out. Greedy, sampling (temperature,
seed) or beam search.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from baselines.cau.data import EOD, TrackMusic, Vocabulary, sod
from baselines.cau.ngram import NgramModel


@dataclass
class Generated:
    tokens: list[str]  # without SOD and EOD
    start_beats: list[int]  # grid beat of each token
    n_beats: list[int]
    ended_by: str  # 'EOD' or 'music end'

    def steps(self, music: TrackMusic) -> list[tuple[str, int, int, float]]:
        """(CAU, start grid beat, beats, start time [s]) of each generated token."""
        return [(t, b, n, music.beat_time(b)) for t, b, n in zip(self.tokens, self.start_beats, self.n_beats)]


def _limit(music: TrackMusic) -> int:
    return len(music.grid_s)


@torch.no_grad()
def generate(model, vocab: Vocabulary, music: TrackMusic, dance_type: str, method: str = "greedy",
             temperature: float = 1.0, seed: int = 0, beam: int = 5, max_tokens: int = 2000) -> Generated:
    """Generate with a neural model (ChoreoNet, NonRecurrent, OneToOne) or an :class:`NgramModel`."""
    allowed = vocab.allowed(dance_type)
    trained = sorted({t for t in vocab.dance_type.values() if t})
    if dance_type not in trained:
        raise ValueError(f"the model was trained on dance types {trained}, not {dance_type!r}")
    if method == "beam":
        return _beam(model, vocab, music, _MusicCache(model, music), dance_type, allowed, beam, max_tokens)
    cache = _MusicCache(model, music)
    rng = np.random.default_rng(seed)
    b, state, prev = 0, None, sod(dance_type)
    out, starts, lens = [], [], []
    while b < _limit(music) and len(out) < max_tokens:
        logp, state = _next_logp(model, vocab, cache, dance_type, allowed, b, prev, state, out)
        if method == "greedy":
            k = int(np.argmax(logp))
        elif method == "sample":
            z = np.where(allowed, logp / max(temperature, 1e-6), -np.inf)
            p = np.exp(z - z.max())
            k = int(rng.choice(len(p), p=p / p.sum()))
        else:
            raise ValueError(f"unknown generation method {method!r}; use greedy, sample or beam")
        tok = vocab.tokens[k]
        if tok == EOD:
            return Generated(out, starts, lens, "EOD")
        n = max(1, vocab.beats[tok])
        out.append(tok)
        starts.append(b)
        lens.append(n)
        b += n
        prev = tok
    return Generated(out, starts, lens, "music end")


class _MusicCache:
    """Encoded music m_t of every grid beat, computed once in batches (None for the n-gram)."""

    def __init__(self, model, music: TrackMusic, batch: int = 256):
        self.m = None
        if not isinstance(model, NgramModel):
            feats = []
            for i in range(0, len(music.grid_s), batch):
                w = np.stack([music.window(music.beat_time(b)) for b in range(i, min(i + batch, len(music.grid_s)))])
                feats.append(model.encoder(torch.from_numpy(w)))  # (n, 14, 1000) -> (n, music_dim)
            self.m = torch.cat(feats)  # (n_beats, music_dim)


def _next_logp(model, vocab, cache, dance_type, allowed, b, prev, state, history):
    """(log-probabilities (V,) over allowed tokens, new decoder state)."""
    if isinstance(model, NgramModel):
        p = model.probs(dance_type, history, allowed)
        return np.log(np.maximum(p, 1e-30)), None
    prev_t = torch.tensor([vocab.index[prev]])
    logits, state = model.step(cache.m[b:b + 1], prev_t, state)
    logits = logits[0].numpy().astype(np.float64)
    logits[~allowed] = -np.inf
    m = logits.max()
    return logits - (m + math.log(np.exp(logits - m).sum())), state


def _beam(model, vocab, music, cache, dance_type, allowed, width, max_tokens) -> Generated:
    # each hypothesis: (score, tokens, starts, lens, beat, state, finished_by)
    beams = [(0.0, [], [], [], 0, None, None)]
    done = []
    while beams:
        cand = []
        for score, toks, st, ln, b, state, _ in beams:
            if b >= _limit(music) or len(toks) >= max_tokens:
                done.append((score, toks, st, ln, b, state, "music end"))
                continue
            logp, new_state = _next_logp(model, vocab, cache, dance_type, allowed, b, toks[-1] if toks else sod(dance_type), state, toks)
            for k in np.argsort(logp)[::-1][:width]:
                if not np.isfinite(logp[k]):
                    continue
                tok = vocab.tokens[k]
                if tok == EOD:
                    done.append((score + logp[k], toks, st, ln, b, new_state, "EOD"))
                else:
                    n = max(1, vocab.beats[tok])
                    cand.append((score + logp[k], toks + [tok], st + [b], ln + [n], b + n, new_state, None))
        # compare hypotheses by score per beat covered, so longer dances are not penalised for length
        beams = sorted(cand, key=lambda h: h[0] / max(h[4], 1), reverse=True)[:width]
        if len(done) >= width and beams and max(d[0] / max(d[4], 1) for d in done) > beams[0][0] / max(beams[0][4], 1):
            break
    best = max(done, key=lambda h: h[0] / max(h[4], 1))
    return Generated(best[1], best[2], best[3], best[6])

