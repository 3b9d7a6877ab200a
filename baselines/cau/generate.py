"""Algorithm 1 of the paper: generate a CAU sequence for a piece of music.

Choose the start beat (the model's start head; the n-gram takes its type's most
common start), then from the dance type's ``SOD``: read m_t at the current beat,
decode the next step among the dance type's tokens, advance by its beats, until
``EOD`` or the end of the music. Three ways to bound the dance:

* free (the paper's): the model decides start and end; with ``timing``, weighed with the type's start and length
  priors from the run's training dances (:mod:`choreo.baselines.cau.priors`);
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
from sacrebleu.metrics.helpers import extract_all_word_ngrams

from choreo.baselines.cau.choreonet import MAX_BAR, position_features
from choreo.baselines.cau.data import EOD, NIL, TrackMusic, Vocabulary, sod
from choreo.baselines.cau.ngram import NgramModel
from choreo.baselines.cau.priors import NO_TIMING, TimingPrior, TimingSettings, repeat_blocked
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
        memo: dict | None = None,
        timing: TimingSettings = NO_TIMING,
        prior: TimingPrior | None = None,
    ):
        self.model, self.vocab, self.music, self.dance_type, self.bounds = model, vocab, music, dance_type, bounds
        self.no_repeat, self.lm, self.lm_weight = no_repeat, lm, lm_weight
        self.timing, self.prior = timing, prior
        # the priors' weights; 0 where the run has no grammar to learn them from
        self.start_weight = timing.start_weight if prior is not None else 0.0
        self.end_weight = timing.end_weight if prior is not None else 0.0
        self.repeat_cap = prior.repeat_limit(dance_type) if prior is not None and timing.limit_repeats else 0
        self.allowed = vocab.allowed(dance_type)
        self.beats = np.array([max(1, vocab.beats[t]) for t in vocab.tokens])
        self.eod = vocab.index[EOD]
        self.neural = not isinstance(model, NgramModel)
        self.enc = enc
        # start and end scores depend on the music (and the start) only: candidates of one decode share them
        self.memo = {} if memo is None else memo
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
            return int(np.argmax(self.prior.start_logp(self.dance_type, s_n))) if self.start_weight else 0
        if "start" not in self.memo:
            times = torch.zeros(1, S)
            times[0, :s_n] = torch.from_numpy(self.music.grid_s[:s_n].astype(np.float32))
            bar = torch.zeros(1, S, MAX_BAR)
            bar[0, :s_n] = self._bars()[:s_n]
            valid = torch.zeros(1, S, dtype=torch.bool)
            valid[0, :s_n] = True
            self.memo["start"] = self.model.start_logits(
                self.enc, times, bar, torch.tensor([list(DANCE_TYPES).index(self.dance_type)]), valid
            )[0].numpy()
        logits = self.memo["start"][:s_n]
        if self.start_weight:
            logits = logits + self.start_weight * self.prior.start_logp(self.dance_type, s_n)
        if method == "sample":
            p = np.exp(logits[:s_n] - logits[:s_n].max())
            return int(rng.choice(s_n, p=p / p.sum()))
        return int(np.argmax(logits[:s_n]))

    def end(self, start: int, method: str, rng: np.random.Generator) -> int | None:
        """The end beat the model's end head chooses after ``start``, weighed with the length prior (None: the dance
        ends by EOD, as the n-gram's without the prior)."""
        heads = self.neural and self.enc is not None
        e_n = 0
        if heads:
            e_n = max(0, min(self.model.cfg.end_beats, self.music.beats_in_music() - start))  # past the grid too
        if not self.end_weight:
            return self._pick_end(start, e_n, self._end_head(start, e_n), method, rng) if e_n >= 2 else None
        n = max(e_n, self.prior.longest_beats(self.dance_type))
        z = np.zeros(n)  # the n-gram has no head: the prior alone
        if e_n >= 2:
            head = self._end_head(start, e_n)
            z[:e_n] = head[:e_n]
            z[e_n:] = head[e_n - 1]  # past the music the head has nothing to read: its score at the music's end
        if ("length", n) not in self.memo:
            self.memo["length", n] = self.prior.length_logp(self.dance_type, n)
        return self._pick_end(start, n, z + self.end_weight * self.memo["length", n], method, rng)

    def _end_head(self, start: int, e_n: int) -> np.ndarray:
        """(end_beats,) the end head's logits of ending 0..end_beats-1 beats after ``start`` (-inf past ``e_n``)."""
        if ("end", start) in self.memo:
            return self.memo["end", start]
        E = self.model.cfg.end_beats
        beats = start + np.arange(e_n)
        times = torch.zeros(1, E)
        times[0, :e_n] = torch.from_numpy(self.music.beat_times(beats).astype(np.float32))
        bar = torch.zeros(1, E, MAX_BAR)
        bar[0, :e_n] = self._bars()[start : start + e_n]
        valid = torch.zeros(1, E, dtype=torch.bool)
        valid[0, 1:e_n] = True
        logits = self.model.end_logits(
            self.enc,
            times,
            bar,
            torch.arange(E)[None],
            torch.tensor([list(DANCE_TYPES).index(self.dance_type)]),
            valid,
            torch.tensor([self.music.duration_s], dtype=torch.float32),
        )[0].numpy()
        self.memo["end", start] = logits
        return logits

    @staticmethod
    def _pick_end(start: int, e_n: int, logits: np.ndarray, method: str, rng: np.random.Generator) -> int:
        if method == "sample":
            z = logits[1:e_n]
            p = np.exp(z - z.max())
            return start + 1 + int(rng.choice(e_n - 1, p=p / p.sum()))
        return start + int(np.argmax(logits[:e_n]))

    def _bars(self) -> torch.Tensor:
        """(beats_in_music, MAX_BAR) one-hot bar position of every grid beat, built once per decode (each sampled
        start asks the end head about hundreds of beats)."""
        if "bars" not in self.memo:
            n = max(len(self.music.grid_s), self.music.beats_in_music())
            pos = np.minimum([self.music.bar_position(b) for b in range(n)], MAX_BAR - 1)
            bars = torch.zeros(n, MAX_BAR)
            bars[torch.arange(n), torch.from_numpy(np.asarray(pos, dtype=np.int64))] = 1.0
            self.memo["bars"] = bars
        return self.memo["bars"]

    def limit(self) -> int:
        """The first beat no step may start on."""
        if self.bounds.end_beat is not None:
            return int(self.bounds.end_beat)
        if self.bounds.n_steps is not None:
            return 10**9  # the expert's count decides; a dance may outlast the detected grid
        return max(len(self.music.grid_s), self.music.beats_in_music())  # free: until the music ends

    def constraints(self, b: int, history: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """(V,) the tokens allowed at grid beat ``b`` under the bounds, and (V,) their closing scores."""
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
        if self.repeat_cap:
            # no 4-gram more often than the type's training dances ever repeat one (a Tango repeats its chains)
            block = repeat_blocked(history, self.vocab.tokens, self.repeat_cap)
            if (mask & ~block).any():
                mask &= ~block
        return mask, self._closing(b, history, mask)

    def combine(self, z: np.ndarray | None, history: list[str], mask: np.ndarray, close: np.ndarray) -> np.ndarray:
        """(V,) normalised log-probabilities of the next token from the network's (V,) log-softmax ``z`` (None
        for the n-gram), the n-gram fusion, the closing scores and the mask."""
        if self.neural:
            if self.lm is not None and self.lm_weight:
                z = z + self.lm_weight * self.lm.logp(self.dance_type, history, mask)  # shallow fusion
            z = z + close
            z[~mask] = -np.inf
            mx = z.max()
            return z - (mx + np.log(np.exp(z - mx).sum()))
        z = np.where(mask, self.model.logp(self.dance_type, history, mask) + close, -np.inf)
        mx = z.max()
        return z - (mx + np.log(np.exp(z - mx).sum())) if np.isfinite(mx) else z

    def logp(self, b: int, start: int, history: list[str], state) -> tuple[np.ndarray, object]:
        """(V,) log-probabilities of the next token at grid beat ``b`` under the bounds, and the decoder's new state."""
        mask, close = self.constraints(b, history)
        z = None
        if self.neural:
            z, state = _network([self], [b], [start], [history], state)
            z = z[0]
        return self.combine(z, history, mask, close), state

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


def _network(ctxs: list[_Context], beats: list[int], starts: list[int], histories: list[list[str]], state):
    """One decoder step for B dances of the same model and track, each under its own bounds: (B, V) float64
    log-softmax and the new state. Sampled MBR candidates go through here together, as one batch."""
    c0 = ctxs[0]
    model, music, C = c0.model, c0.music, c0.model.cfg.context_tokens
    pos = np.concatenate(
        [
            position_features(
                np.array([music.bar_position(b)]),
                np.array([b - s]),
                np.array([c.bounds.end_beat - b]) if c.bounds.end_beat is not None else None,
                c.enc is not None,
            )
            for c, b, s in zip(ctxs, beats, starts)
        ]
    )  # (B, N_POS)
    B = len(ctxs)
    times = torch.tensor([[music.beat_time(b)] for b in beats], dtype=torch.float32)  # (B, 1) [s]
    enc = None if c0.enc is None else c0.enc.expand(B, -1, -1)  # (B, D, L), a view of the one encoding
    m = model.music(enc, times, torch.ones(B, dtype=torch.bool))[:, 0]  # (B, music_dim)
    prev = torch.tensor(
        [[c0.vocab.index[t] for t in reversed(([sod(c0.dance_type)] * C + list(h))[-C:])] for h in histories]
    )  # (B, C), most recent first
    logits, state = model.step(m, prev, torch.from_numpy(pos), state)  # (B, V)
    return torch.log_softmax(logits.double(), dim=1).numpy(), state


DECODING_METHODS = ("greedy", "sample", "beam", "mbr")  # how a dance is decoded; the command line offers these
# what a choreographer gets unless they ask otherwise (predict, synthesize, the annotator's draft): MBR scores
# higher than greedy on the k-fold protocol's held-out dances in every bound (RESULTS.md) and takes under a
# second for a 4-minute song. Evaluation commands keep greedy, the paper's decoding, unless told otherwise.
DEFAULT_METHOD = "mbr"
MBR_SAMPLES = 64  # sampled candidates of a minimum-Bayes-risk decode (besides the greedy one)
# the MBR utility: sentence BLEU-4 over steps; effective order, as two short dances may share no 4-gram
MBR_BLEU = BLEU(tokenize="none", effective_order=True)


def mbr_signature() -> str:
    """sacrebleu's signature of the MBR utility (it knows the number of references only after a scoring)."""
    MBR_BLEU.sentence_score("x", ["x"])
    return str(MBR_BLEU.get_signature())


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
    timing: TimingSettings = NO_TIMING,
) -> Generated:
    """Generate with a neural model (ChoreoNet, NonRecurrent, OneToOne) or an :class:`NgramModel`.

    ``no_repeat`` = k > 0: a step that would repeat a k-gram of steps already in the dance is not
    chosen (unless nothing else is allowed). ``lm`` with ``lm_weight`` > 0: a neural model's
    log-probabilities plus ``lm_weight`` times the n-gram's (shallow fusion).
    In free mode a neural model's end head sets the end, and the dance fills that span.
    ``mbr``: ``mbr_samples`` dances sampled at ``temperature`` (seeds ``seed``, ``seed + 1``, ...) and the
    greedy one; the one with the highest mean sentence BLEU-4 of its steps against the others.
    ``timing``: how much the start, length and repeat priors of the run's n-gram (:mod:`choreo.baselines.cau.priors`)
    weigh in a free dance's start and end and in every step (the default, ``NO_TIMING``: not at all, the paper's).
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

        memo: dict = {}
        grammar = model if isinstance(model, NgramModel) else lm
        prior = TimingPrior.from_ngram(grammar, vocab) if grammar is not None and timing != NO_TIMING else None

        def ctx() -> _Context:
            return _Context(model, vocab, music, dance_type, bounds, no_repeat, lm, lm_weight, enc, memo, timing, prior)

        if method == "beam":
            c = ctx()
            return _beam(c, _open(c, "greedy", np.random.default_rng(seed)), beam, max_steps)
        if method != "mbr":
            return _decode([ctx()], method, temperature, [seed], max_steps)[0]
        if mbr_samples < 1:
            raise ValueError(f"MBR needs at least 1 sampled candidate, not {mbr_samples}")
        greedy = _decode([ctx()], "greedy", temperature, [seed], max_steps)
        sampled = _decode(
            [ctx() for _ in range(mbr_samples)],
            "sample",
            temperature,
            [seed + i for i in range(mbr_samples)],
            max_steps,
        )
        return mbr_choice(greedy + sampled)
    finally:
        torch.set_num_threads(threads)


@torch.no_grad()
def free_span(
    model,
    vocab: Vocabulary,
    music: TrackMusic,
    dance_type: str,
    lm: NgramModel | None = None,
    timing: TimingSettings = NO_TIMING,
) -> tuple[int, int | None]:
    """Where a free greedy dance starts and ends (exclusive; None: it ends by EOD), without decoding its steps."""
    grammar = model if isinstance(model, NgramModel) else lm
    prior = TimingPrior.from_ngram(grammar, vocab) if grammar is not None and timing != NO_TIMING else None
    if hasattr(model, "eval"):
        model.eval()
    c = _Context(model, vocab, music, dance_type, Bounds(), lm=lm, timing=timing, prior=prior)
    start = _open(c, "greedy", np.random.default_rng(0))
    return start, c.bounds.end_beat


def mbr_choice(candidates: list[Generated]) -> Generated:
    """The candidate whose steps have the highest mean sentence BLEU-4 against every other candidate's steps
    (duplicates count as often as they were drawn; ties go to the earliest candidate, the greedy one first).

    The score is sacrebleu's (``MBR_BLEU``'s settings, through ``BLEU.compute_bleu``); only the n-gram
    counting is done here, once per distinct candidate instead of once per pair (65 candidates make
    4,160 pairs: the counting was most of an MBR decode's time).
    """
    text = [" ".join(g.tokens) for g in candidates]
    drawn = Counter(text)
    unique = list(drawn)
    if len(unique) == 1:
        return candidates[0]
    order = MBR_BLEU.max_ngram_order
    grams = [extract_all_word_ngrams(h, 1, order) for h in unique]  # (n-gram counts, length) per distinct dance
    ids: dict[tuple, int] = {}
    for g, _ in grams:
        for k in g:
            ids.setdefault(k, len(ids))
    counts = np.zeros((len(unique), len(ids)), np.int64)  # (U, G) each dance's count of each n-gram
    for u, (g, _) in enumerate(grams):
        counts[u, [ids[k] for k in g]] = list(g.values())
    gram_order = np.array([len(k) for k in ids])  # (G,) 1..order
    # clipped matches of hypothesis u against every reference, per n-gram order: (U, order, U); totals (U, order).
    # Only u's own n-grams can match, so each row looks at those columns alone.
    matched = np.zeros((len(unique), order, len(unique)), np.int64)
    totals = np.zeros((len(unique), order), np.int64)
    for u in range(len(unique)):
        cols = np.flatnonzero(counts[u])
        clipped = np.minimum(counts[u, cols], counts[:, cols])  # (U, n-grams of u)
        for n in range(order):
            of_n = gram_order[cols] == n + 1
            matched[u, n] = clipped[:, of_n].sum(-1)
            totals[u, n] = counts[u, cols[of_n]].sum()
    length = [n for _, n in grams]
    n_drawn = [drawn[h] for h in unique]
    gain = [
        sum(
            n_drawn[v]
            * MBR_BLEU.compute_bleu(
                matched[u, :, v].tolist(),
                totals[u].tolist(),
                length[u],
                length[v],
                smooth_method=MBR_BLEU.smooth_method,
                smooth_value=MBR_BLEU.smooth_value,
                effective_order=MBR_BLEU.effective_order,
                max_ngram_order=order,
            ).score
            for v in range(len(unique))
            if v != u
        )
        + (n_drawn[u] - 1) * 100.0  # the candidate's own other draws agree with it fully
        for u in range(len(unique))
    ]
    best = unique[max(range(len(unique)), key=lambda u: (gain[u], -text.index(unique[u])))]
    return candidates[text.index(best)]


def _open(ctx: _Context, method: str, rng: np.random.Generator) -> int:
    """The dance's start beat; in free mode the model's end head then turns the bounds into a span."""
    start = ctx.start(method, rng)
    if ctx.bounds.mode == "free":
        end = ctx.end(start, method, rng)
        if end is not None and end > start:
            ctx.bounds = Bounds(start_beat=start, end_beat=end)
    return start


def _decode(ctxs: list[_Context], method: str, temperature: float, seeds: list[int], max_steps: int) -> list[Generated]:
    """Greedy or sampled dances, one per context (same model and track; each its own bounds and seed), decoded
    in lockstep so that a neural model runs one batch per step for all of them. A dance's draws come from its
    own generator in the order a lone decode makes them, so a candidate does not depend on the others."""
    rngs = [np.random.default_rng(s) for s in seeds]
    starts = [_open(c, method, r) for c, r in zip(ctxs, rngs)]
    beat = list(starts)
    out: list[list[str]] = [[] for _ in ctxs]
    at: list[list[int]] = [[] for _ in ctxs]
    lens: list[list[int]] = [[] for _ in ctxs]
    ended: list[str | None] = [None] * len(ctxs)
    limits = [c.limit() for c in ctxs]
    neural = ctxs[0].neural
    state = None
    while True:
        for i, c in enumerate(ctxs):
            if ended[i] is None and (beat[i] >= limits[i] or len(out[i]) >= max_steps):
                ended[i] = _ending(c.bounds, len(out[i]))
            elif ended[i] is None and c.bounds.n_steps is not None and len(out[i]) >= c.bounds.n_steps:
                ended[i] = "steps"
        live = [i for i in range(len(ctxs)) if ended[i] is None]
        if not live:
            break
        z = None
        if neural:
            # every dance stays in the batch (a finished one repeats its last input) so the state keeps its rows
            z, state = _network(ctxs, beat, starts, out, state)
        for i in live:
            c = ctxs[i]
            mask, close = c.constraints(beat[i], out[i])
            logp = c.combine(None if z is None else z[i].copy(), out[i], mask, close)
            if not np.isfinite(logp).any():
                ended[i] = _ending(c.bounds, len(out[i]))  # nothing fits what is left of the span
                continue
            if method == "greedy":
                k = int(np.argmax(logp))
            else:
                q = np.where(np.isfinite(logp), logp / max(temperature, 1e-6), -np.inf)
                p = np.exp(q - q.max())
                k = int(rngs[i].choice(len(p), p=p / p.sum()))
            tok = c.vocab.tokens[k]
            if tok == EOD:
                ended[i] = "EOD"
                continue
            out[i].append(tok)
            at[i].append(beat[i])
            lens[i].append(int(c.beats[k]))
            beat[i] += int(c.beats[k])
    return [Generated(o, a, n, s, e) for o, a, n, s, e in zip(out, at, lens, starts, ended)]


def _ending(bounds: Bounds, n_out: int) -> str:
    """Why a dance that did not choose EOD ended."""
    if bounds.n_steps is not None and n_out >= bounds.n_steps:
        return "steps"
    return "span full" if bounds.end_beat is not None else "music end"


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
