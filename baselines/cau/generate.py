"""Algorithm 1 of the paper: generate a CAU sequence for a piece of music.

Choose the start beat (the model's start head; the n-gram takes its type's most
common start), then from the dance type's ``SOD``: read m_t at the current beat,
decode the next step among the dance type's tokens, advance by its beats, until
``EOD`` or the end of the music. Three ways to bound the dance:

* free (the paper's): the model decides start and end;
* a span (``start_beat``, ``end_beat``): the user's "dance from here to here";
  steps that would overrun the span are not allowed and the dance ends when it is full;
* ``n_steps``: exactly that many steps (``EOD`` not allowed before), e.g. the
  expert's count, to compare grammars at equal length.

Greedy, sampling (temperature, seed), beam search (scores normalised by steps) or minimum
Bayes risk (``mbr``: the greedy dance and ``mbr_samples`` sampled ones, all under the same bounds;
the one with the highest mean sentence BLEU-4 against the others is kept, since the sampled dances
stand for what the model believes an expert would dance), optionally never repeating a k-gram of
steps (``no_repeat``). In a bounded dance, a step that would be the
last also scores how likely the type's n-gram ends a dance after it (see ``_Context._closing``).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
import torch
from sacrebleu.metrics import BLEU

from choreo.baselines.cau.choreonet import MAX_BAR, position_features
from choreo.baselines.cau.data import EOD, NIL, TrackMusic, Vocabulary, sod
from choreo.baselines.cau.ngram import NgramModel
from choreo.dataset.records import DANCE_TYPES


@dataclass(frozen=True)
class Bounds:
    """How a generated dance is bounded; all None = free."""

    start_beat: int | None = None
    end_beat: int | None = None  # exclusive: the dance fills [start_beat, end_beat)
    n_steps: int | None = None

    @property
    def mode(self) -> str:
        return "steps" if self.n_steps is not None else "span" if self.end_beat is not None else "free"


@dataclass
class Generated:
    tokens: list[str]  # the steps, without SOD, EOD or the waits before the start
    start_beats: list[int]  # grid beat of each step
    n_beats: list[int]
    start_beat: int  # grid beat of the dance's start
    ended_by: str  # 'EOD', 'music end', 'span full' or 'steps'

    def with_waits(self) -> list[str]:
        """The paper's sequence: a NIL per grid beat before the start, then the steps."""
        return [NIL] * self.start_beat + self.tokens

    def steps(self, music: TrackMusic) -> list[tuple[str, int, int, float]]:
        """(CAU, start grid beat, beats, start time [s]) of each step."""
        return [(t, b, n, music.beat_time(b)) for t, b, n in zip(self.tokens, self.start_beats, self.n_beats)]

    @property
    def total_beats(self) -> int:
        return int(sum(self.n_beats))


class _Context:
    """What every step needs: the encoded track, the allowed tokens and the bounds."""

    def __init__(
        self,
        model,
        vocab: Vocabulary,
        music: TrackMusic,
        dance_type: str,
        bounds: Bounds,
        no_repeat: int = 0,
        lm: NgramModel | None = None,
        lm_weight: float = 0.0,
        enc: torch.Tensor | None = None,
    ):
        self.model, self.vocab, self.music, self.dance_type, self.bounds = model, vocab, music, dance_type, bounds
        self.no_repeat, self.lm, self.lm_weight = no_repeat, lm, lm_weight
        self.allowed = vocab.allowed(dance_type)
        self.beats = np.array([max(1, vocab.beats[t]) for t in vocab.tokens])
        self.eod = vocab.index[EOD]
        self.neural = not isinstance(model, NgramModel)
        self.enc = enc
        if self.enc is None and self.neural and model.cfg.use_music:
            self.enc = model.encoder(torch.from_numpy(music.features)[None])  # (1, D, L)

    def start(self, method: str, rng: np.random.Generator) -> int:
        if self.bounds.start_beat is not None:
            return int(self.bounds.start_beat)
        if not self.neural:
            return min(self.model.start_beat.get(self.dance_type, 0), len(self.music.grid_s) - 1)
        S = self.model.cfg.start_beats
        s_n = min(S, len(self.music.grid_s))
        if self.enc is None:
            return 0
        times = torch.zeros(1, S)
        times[0, :s_n] = torch.from_numpy(self.music.grid_s[:s_n].astype(np.float32))
        bar = torch.zeros(1, S, MAX_BAR)
        for b in range(s_n):
            bar[0, b, min(self.music.bar_position(b), MAX_BAR - 1)] = 1.0
        valid = torch.zeros(1, S, dtype=torch.bool)
        valid[0, :s_n] = True
        logits = self.model.start_logits(
            self.enc, times, bar, torch.tensor([list(DANCE_TYPES).index(self.dance_type)]), valid
        )[0].numpy()
        if method == "sample":
            p = np.exp(logits[:s_n] - logits[:s_n].max())
            return int(rng.choice(s_n, p=p / p.sum()))
        return int(np.argmax(logits[:s_n]))

    def end(self, start: int, method: str, rng: np.random.Generator) -> int | None:
        """The end beat the model's end head chooses after ``start`` (None for the n-gram, which ends by EOD)."""
        if not self.neural or self.enc is None:
            return None
        E = self.model.cfg.end_beats
        e_n = max(0, min(E, len(self.music.grid_s) - start))
        if e_n < 2:
            return None
        beats = start + np.arange(e_n)
        times = torch.zeros(1, E)
        times[0, :e_n] = torch.from_numpy(self.music.grid_s[beats].astype(np.float32))
        bar = torch.zeros(1, E, MAX_BAR)
        for i, b in enumerate(beats):
            bar[0, i, min(self.music.bar_position(int(b)), MAX_BAR - 1)] = 1.0
        valid = torch.zeros(1, E, dtype=torch.bool)
        valid[0, 1:e_n] = True
        logits = self.model.end_logits(
            self.enc, times, bar, torch.arange(E)[None], torch.tensor([list(DANCE_TYPES).index(self.dance_type)]), valid
        )[0].numpy()
        if method == "sample":
            z = logits[1:e_n]
            p = np.exp(z - z.max())
            return start + 1 + int(rng.choice(e_n - 1, p=p / p.sum()))
        return start + int(np.argmax(logits[:e_n]))

    def limit(self) -> int:
        """The first beat no step may start on."""
        if self.bounds.end_beat is not None:
            return int(self.bounds.end_beat)
        if self.bounds.n_steps is not None:
            return 10**9  # the expert's count decides; a dance may outlast the detected grid
        return len(self.music.grid_s)

    def logp(self, b: int, start: int, history: list[str], state) -> tuple[np.ndarray, object]:
        """(V,) log-probabilities of the next token at grid beat ``b`` under the bounds, and the decoder's new state."""
        mask = self.allowed.copy()
        bd = self.bounds
        if bd.end_beat is not None:
            left = bd.end_beat - b
            mask &= (self.beats <= left) | (np.arange(len(mask)) == self.eod)
            if (mask & (np.arange(len(mask)) != self.eod)).any():
                mask[self.eod] = False  # a span is filled, not left early
        if bd.n_steps is not None:
            mask[self.eod] = len(history) >= bd.n_steps
        k = self.no_repeat
        if k and len(history) >= k - 1:
            # no k-gram twice: greedy decoders otherwise circle in one chain of figures
            seen = {tuple(history[i : i + k]) for i in range(len(history) - k + 1)}
            tail = tuple(history[len(history) - k + 1 :]) if k > 1 else ()
            block = np.array([tail + (t,) in seen for t in self.vocab.tokens])
            if (mask & ~block).any():
                mask &= ~block
        close = self._closing(b, history, mask)
        if self.neural:
            remaining = np.array([bd.end_beat - b]) if bd.end_beat is not None else None
            pos = position_features(
                np.array([self.music.bar_position(b)]), np.array([b - start]), remaining, self.enc is not None
            )
            m = self.model.music(
                self.enc, torch.tensor([[self.music.beat_time(b)]], dtype=torch.float32), torch.tensor([True])
            )[:, 0]
            C = self.model.cfg.context_tokens
            hist = [sod(self.dance_type)] * C + list(history)
            prev = torch.tensor([[self.vocab.index[t] for t in reversed(hist[-C:])]])  # (1, C), most recent first
            logits, state = self.model.step(m, prev, torch.from_numpy(pos), state)
            z = torch.log_softmax(logits[0].double(), dim=0).numpy()
            if self.lm is not None and self.lm_weight:
                z = z + self.lm_weight * self.lm.logp(
                    self.dance_type, history, mask
                )  # shallow fusion with the type's n-gram
            z = z + close
            z[~mask] = -np.inf
            mx = z.max()
            return z - (mx + np.log(np.exp(z - mx).sum())), state
        z = np.where(mask, self.model.logp(self.dance_type, history, mask) + close, -np.inf)
        mx = z.max()
        return (z - (mx + np.log(np.exp(z - mx).sum())) if np.isfinite(mx) else z), None

    def _closing(self, b: int, history: list[str], mask: np.ndarray) -> np.ndarray:
        """(V,) log P(EOD | the steps so far + token) by the type's n-gram for tokens that would end a bounded dance,
        else 0.

        A bounded dance ends where its span is full or its steps are counted, not by EOD, so nothing
        else asks whether its last step is one a dance ends on; the grammar knows (a Cha-cha's last
        figure is its closing one in most of the release's dances).
        """
        out = np.zeros(len(mask))
        grammar = self.lm if self.neural else self.model
        bd = self.bounds
        if grammar is None:
            return out
        if bd.n_steps is not None:
            final = mask.copy() if len(history) == bd.n_steps - 1 else np.zeros(len(mask), bool)
        elif bd.end_beat is not None:
            final = mask & (self.beats == bd.end_beat - b)
        else:
            return out
        final[self.eod] = False
        for j in np.flatnonzero(final):
            out[j] = grammar.logp(self.dance_type, history + [self.vocab.tokens[j]], self.allowed)[self.eod]
        return np.maximum(out, -50.0)  # a step the grammar never saw end a dance is unlikely, not impossible


DECODING_METHODS = ("greedy", "sample", "beam", "mbr")  # how a dance is decoded; the command line offers these
MBR_SAMPLES = 64  # sampled candidates of a minimum-Bayes-risk decode (besides the greedy one)
# the MBR utility: sentence BLEU-4 over steps; effective order, as two short dances may share no 4-gram
MBR_BLEU = BLEU(tokenize="none", effective_order=True)


@torch.no_grad()
def generate(
    model,
    vocab: Vocabulary,
    music: TrackMusic,
    dance_type: str,
    method: str = "greedy",
    bounds: Bounds = Bounds(),
    temperature: float = 1.0,
    seed: int = 0,
    beam: int = 5,
    max_steps: int = 2000,
    no_repeat: int = 0,
    lm: NgramModel | None = None,
    lm_weight: float = 0.0,
    mbr_samples: int = MBR_SAMPLES,
) -> Generated:
    """Generate with a neural model (ChoreoNet, NonRecurrent, OneToOne) or an :class:`NgramModel`.

    ``no_repeat`` = k > 0: a step that would repeat a k-gram of steps already in the dance is not
    chosen (unless nothing else is allowed). ``lm`` with ``lm_weight`` > 0: a neural model's
    log-probabilities plus ``lm_weight`` times the n-gram's (shallow fusion).
    In free mode a neural model's end head sets the end, and the dance fills that span.
    ``mbr``: ``mbr_samples`` dances sampled at ``temperature`` (seeds ``seed``, ``seed + 1``, ...) and the
    greedy one; the one with the highest mean sentence BLEU-4 of its steps against the others.
    """
    trained = sorted({t for t in vocab.dance_type.values() if t})
    if dance_type not in trained:
        raise ValueError(f"the model was trained on dance types {trained}, not {dance_type!r}")
    if method not in DECODING_METHODS:
        raise ValueError(f"unknown generation method {method!r}; use {', '.join(DECODING_METHODS)}")
    if bounds.start_beat is not None and bounds.end_beat is not None and bounds.end_beat <= bounds.start_beat:
        raise ValueError(f"the span's end beat {bounds.end_beat} is not after its start beat {bounds.start_beat}")
    if hasattr(model, "eval"):
        model.eval()
    threads = torch.get_num_threads()
    # a decoding step is a few tiny matrix products: a thread pool only adds wake-up latency
    # (measured on a loaded 2-core machine: 56 ms per step with 2 threads, about 1 ms with one)
    torch.set_num_threads(1)
    try:
        enc = None
        if not isinstance(model, NgramModel) and model.cfg.use_music:
            enc = model.encoder(torch.from_numpy(music.features)[None])  # (1, D, L), shared by every candidate

        def one(how: str, s: int) -> Generated:
            ctx = _Context(model, vocab, music, dance_type, bounds, no_repeat, lm, lm_weight, enc)
            return _generate(ctx, how, bounds, temperature, s, beam, max_steps)

        if method != "mbr":
            return one(method, seed)
        if mbr_samples < 1:
            raise ValueError(f"MBR needs at least 1 sampled candidate, not {mbr_samples}")
        return mbr_choice([one("greedy", seed)] + [one("sample", seed + i) for i in range(mbr_samples)])
    finally:
        torch.set_num_threads(threads)


def mbr_choice(candidates: list[Generated]) -> Generated:
    """The candidate whose steps have the highest mean sentence BLEU-4 against every other candidate's steps
    (duplicates count as often as they were drawn; ties go to the earliest candidate, the greedy one first)."""
    text = [" ".join(g.tokens) for g in candidates]
    drawn = Counter(text)
    unique = list(drawn)
    if len(unique) == 1:
        return candidates[0]
    gain = {
        h: sum(n * MBR_BLEU.sentence_score(h, [r]).score for r, n in drawn.items() if r != h)
        + (drawn[h] - 1) * 100.0  # the candidate's own other draws agree with it fully
        for h in unique
    }
    best = max(unique, key=lambda h: (gain[h], -text.index(h)))
    return candidates[text.index(best)]


def _generate(ctx: _Context, method, bounds, temperature, seed, beam, max_steps) -> Generated:
    vocab = ctx.vocab
    rng = np.random.default_rng(seed)
    start = ctx.start(method, rng)
    if bounds.mode == "free":
        end = ctx.end(start, method, rng)
        if end is not None and end > start:
            ctx.bounds = bounds = Bounds(start_beat=start, end_beat=end)
    if method == "beam":
        return _beam(ctx, start, beam, max_steps)
    b, state = start, None
    out, starts, lens = [], [], []
    limit = ctx.limit()
    while b < limit and len(out) < max_steps:
        if bounds.n_steps is not None and len(out) >= bounds.n_steps:
            return Generated(out, starts, lens, start, "steps")
        logp, state = ctx.logp(b, start, out, state)
        if not np.isfinite(logp).any():
            break  # nothing fits what is left of the span
        if method == "greedy":
            k = int(np.argmax(logp))
        else:
            z = np.where(np.isfinite(logp), logp / max(temperature, 1e-6), -np.inf)
            p = np.exp(z - z.max())
            k = int(rng.choice(len(p), p=p / p.sum()))
        tok = vocab.tokens[k]
        if tok == EOD:
            return Generated(out, starts, lens, start, "EOD")
        n = int(ctx.beats[k])
        out.append(tok)
        starts.append(b)
        lens.append(n)
        b += n
    ended = (
        "steps"
        if bounds.n_steps is not None and len(out) >= bounds.n_steps
        else "span full"
        if bounds.end_beat is not None
        else "music end"
    )
    return Generated(out, starts, lens, start, ended)


def _beam(ctx: _Context, start: int, width: int, max_steps: int) -> Generated:
    # each hypothesis: (score, tokens, starts, lens, beat, state)
    beams = [(0.0, [], [], [], start, None)]
    done: list[tuple[float, list, list, list, str]] = []
    limit = ctx.limit()
    n_steps = ctx.bounds.n_steps

    def norm(score: float, toks: list) -> float:
        return score / max(len(toks), 1)

    while beams:
        cand = []
        for score, toks, st, ln, b, state in beams:
            if b >= limit or len(toks) >= max_steps or (n_steps is not None and len(toks) >= n_steps):
                done.append(
                    (
                        score,
                        toks,
                        st,
                        ln,
                        "steps"
                        if n_steps is not None
                        else "span full"
                        if ctx.bounds.end_beat is not None
                        else "music end",
                    )
                )
                continue
            logp, new_state = ctx.logp(b, start, toks, state)
            if not np.isfinite(logp).any():
                done.append((score, toks, st, ln, "span full"))
                continue
            for k in np.argsort(logp)[::-1][:width]:
                if not np.isfinite(logp[k]):
                    continue
                tok = ctx.vocab.tokens[k]
                if tok == EOD:
                    done.append((score + logp[k], toks, st, ln, "EOD"))
                else:
                    n = int(ctx.beats[k])
                    cand.append((score + logp[k], toks + [tok], st + [b], ln + [n], b + n, new_state))
        beams = sorted(cand, key=lambda h: norm(h[0], h[1]), reverse=True)[:width]
        if len(done) >= width and beams and max(norm(d[0], d[1]) for d in done) > norm(beams[0][0], beams[0][1]):
            break
    best = max(done, key=lambda h: norm(h[0], h[1]))
    return Generated(best[1], best[2], best[3], start, best[4])
