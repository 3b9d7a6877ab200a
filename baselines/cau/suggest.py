"""Next-CAU suggestions for a dance being built, and the best completion of what is accepted so far.

The annotator's strip asks, at the beat cursor: which CAU comes next? Four sources answer, each a distribution over
the dance type's tokens that fit the beats left before the span's end (when it is set):

* ``model``: a ChoreoNet run fed the accepted steps teacher-forced, each with the music window at its own beat, and
  the music window at the cursor (Algorithm 1's ``m_t``), fused with its n-gram as generation does
  (:meth:`choreo.baselines.cau.generate._Context.logp`: the network step, shallow fusion, the closing score of a
  step that would fill the span). Without a run, or without music: ``grammar``, the type's n-gram
  (:class:`~choreo.baselines.cau.ngram.NgramModel`) through the same scorer.
* ``passage``: retrieval. The expert passages of the same type (the training dances) whose steps before a position
  match the accepted steps' longest suffix (the dance's opening counts as a step, so an empty dance matches the
  training dances' openings); the step that followed there. The passages of the longest match vote, one each.
* ``recent``: the CAUs this dance already used, newest first, weighted 1/rank (the palette's "last five", longer).

**Fusion**: a mixture, ``p = sum_s w_s p_s / sum_s w_s`` over the sources that have an answer (a source with no
allowed candidate drops out and its weight is shared by the others). :class:`FusionWeights` holds the weights. The
defaults (0.9 model or grammar, 0.1 passage, 0 recent) are the choice the nested procedure makes most often on the
release: ``choreo evaluate suggest --ngram`` chooses each outer fold's weights from
:data:`~choreo.baselines.cau.simulate.WEIGHT_GRID` (1/0/0, 0.9/0.1/0, 0.8/0.2/0, 0.8/0.1/0.1, 0.7/0.2/0.1) by an
inner 4-fold over that fold's training dances alone, the lowest actions ratio winning; of the 5 folds, 3 chose
0.9/0.1/0 and 2 chose 1/0/0 (inner ratios within 0.002 of each other; on the k-fold protocol's n-gram runs, 3
chose 0.9/0.1/0 and 2 chose 0.8/0.2/0), while both settings with a recent weight lost by 0.03-0.05 in the ratio and
0.05-0.08 in @5, as the recent CAUs crowd out the grammar's lower ranks. The recent source stays for callers that
want it.
A suggestion's ``source`` is the source that gave its CAU the most mass (``w_s p_s``); a retrieved CAU (whatever its
source) names the first passage it came from, dance and grid beat. Each CAU appears once.

Beats are grid beats of the track (the dance's own beats when it has no music); spans are half-open: a step at
beat ``b`` with ``n`` beats fills ``[b, b + n)``, and the span ``[start, end_beat)`` takes a step only if
``b + n <= end_beat``. A suggested step lasts its token's generation beats (``Vocabulary.beats``).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Iterator, cast

import numpy as np
import torch

from choreo.baselines.cau.data import EOD, SOD, Dance, TrackMusic, Vocabulary, sod
from choreo.baselines.cau.generate import Bounds, _Context, _network
from choreo.baselines.cau.ngram import NgramConfig, NgramModel

SOURCES = ("model", "grammar", "passage", "recent")
MAX_MATCH = 8  # longest suffix retrieval looks for: past 8 steps a match is one passage anyway
RECENT_MAX = 8  # distinct CAUs the recent source remembers
STATE_CACHE = 4096  # teacher-forced decoder states kept (one per accepted prefix asked about)


@dataclass(frozen=True, kw_only=True)
class AcceptedStep:
    """A step of the dance: its CAU, the grid beat it starts on and its beats."""

    cau: str
    start_beat: int
    n_beats: int


@dataclass(kw_only=True)
class SuggestContext:
    """What the strip knows at the cursor.

    ``steps`` are the accepted steps in order; ``cursor_beat`` is where the next one goes (normally where the last
    ends); ``end_beat`` (exclusive) bounds the span, None = open. ``music`` carries the track's beat grid
    (``grid_s``, bar positions) and features; None: the suggestions are music-blind.
    """

    dance_type: str
    steps: list[AcceptedStep] = field(default_factory=list)
    cursor_beat: int = 0
    end_beat: int | None = None
    track_id: str | None = None
    music: TrackMusic | None = None

    @property
    def start_beat(self) -> int:
        """The dance's first beat: its first step's, or the cursor's while it is empty."""
        return self.steps[0].start_beat if self.steps else self.cursor_beat

    def history(self) -> list[str]:
        return [s.cau for s in self.steps]

    def then(self, cau: str, n_beats: int) -> "SuggestContext":
        """The context after accepting ``cau`` at the cursor (the cursor moves to its end)."""
        step = AcceptedStep(cau=cau, start_beat=self.cursor_beat, n_beats=n_beats)
        return SuggestContext(
            dance_type=self.dance_type,
            steps=[*self.steps, step],
            cursor_beat=self.cursor_beat + n_beats,
            end_beat=self.end_beat,
            track_id=self.track_id,
            music=self.music,
        )


@dataclass(frozen=True, kw_only=True)
class Suggestion:
    cau: str
    n_beats: int
    score: float  # the fused probability of this CAU being the next step (over the allowed tokens; sums to 1)
    source: str  # one of SOURCES: the source that gave it the most mass
    # retrieved (whatever its source): the first training dance (name) where it followed the matched steps, the grid
    # beat of the step there (the dance's own beats without music), how many steps matched (the opening counts as one)
    passage_dance: str | None = None
    passage_beat: int | None = None
    match_steps: int = 0


@dataclass(frozen=True)
class FusionWeights:
    """Mixture weights of the sources (see the module docstring); ``model`` weighs the grammar when no run is used."""

    model: float = 0.9
    passage: float = 0.1
    recent: float = 0.0


@dataclass(frozen=True)
class _Passage:
    dance: str
    position: int  # index of the step that followed
    beat: int
    cau: str  # the step that followed


class Suggester:
    """The sources of one dance vocabulary: the grammar, an optional run, the training passages.

    Build it once (:meth:`from_dances` for the n-gram alone, :meth:`from_run` for a ChoreoNet run) and ask it per
    cursor move; it caches the track encodings and the decoder states of the prefixes it has seen.
    """

    def __init__(
        self,
        vocab: Vocabulary,
        grammar: NgramModel,
        passages: list[Dance],
        run=None,
        weights: FusionWeights = FusionWeights(),
    ):
        self.vocab, self.grammar, self.run, self.weights = vocab, grammar, run, weights
        self.beats = np.array([max(1, vocab.beats[t]) for t in vocab.tokens])  # (V,)
        self.eod = vocab.index[EOD]
        # suffix (tuple of tokens, SOD first for the opening) -> the passages it precedes, per type
        self.index: dict[str, dict[tuple[str, ...], list[_Passage]]] = {}
        for d in passages:
            seq = [sod(d.dance_type)] + list(d.caus)
            beats = d.step_beats()
            table = self.index.setdefault(d.dance_type, {})
            for j, nxt in enumerate(d.caus):
                if nxt not in vocab.index:
                    continue
                for n in range(1, min(MAX_MATCH, j + 1) + 1):
                    table.setdefault(tuple(seq[j + 1 - n : j + 1]), []).append(_Passage(d.name, j, int(beats[j]), nxt))
        self._enc: dict[int, torch.Tensor | None] = {}
        self._states: OrderedDict[tuple, object] = OrderedDict()

    @classmethod
    def from_dances(cls, vocab: Vocabulary, dances: list[Dance], weights: FusionWeights = FusionWeights()):
        """The n-gram alone (fitted on ``dances``) with ``dances`` as the passages."""
        return cls(vocab, NgramModel(NgramConfig(), vocab.tokens).fit(dances), dances, None, weights)

    @classmethod
    def from_run(cls, run, passages: list[Dance], weights: FusionWeights = FusionWeights()):
        """A trained run: its network and fusion for a neural run (its n-gram as the grammar), its n-gram for an
        n-gram run; ``passages`` should be the run's training dances."""
        if isinstance(run.model, NgramModel):
            return cls(run.vocab, run.model, passages, None, weights)
        grammar = run.lm or NgramModel(NgramConfig(), run.vocab.tokens).fit(passages)
        return cls(run.vocab, grammar, passages, run, weights)

    @property
    def reads_music(self) -> bool:
        return self.run is not None and bool(getattr(self.run.model.cfg, "use_music", False))

    # -- the sources ---------------------------------------------------------------------------------------------

    def _scorer(self, ctx: SuggestContext) -> tuple[_Context, bool]:
        """generate.py's per-step scorer for this context, and whether it is the network's."""
        bounds = Bounds(start_beat=ctx.start_beat, end_beat=ctx.end_beat)
        if self.run is not None and ctx.music is not None:
            key = id(ctx.music)
            c = _Context(
                self.run.model,
                self.vocab,
                ctx.music,
                ctx.dance_type,
                bounds,
                lm=self.run.lm,
                lm_weight=self.run.lm_weight,
                enc=self._enc.get(key),
                memo={},
            )
            self._enc[key] = c.enc  # the track is encoded once
            return c, True
        # the n-gram's scorer never reads the music (only a neural one does)
        return _Context(self.grammar, self.vocab, cast(TrackMusic, ctx.music), ctx.dance_type, bounds), False

    def _state(self, c: _Context, ctx: SuggestContext):
        """The decoder's state after reading the accepted steps (teacher-forced, each at its own beat)."""
        steps = ctx.steps
        base = (id(ctx.music), ctx.start_beat, ctx.end_beat)
        n, state = 0, None
        for i in range(len(steps), 0, -1):  # the longest prefix already read
            hit = self._states.get(base + (tuple(steps[:i]),))
            if hit is not None:
                n, state = i, hit
                self._states.move_to_end(base + (tuple(steps[:i]),))
                break
        hist = ctx.history()
        for i in range(n, len(steps)):
            _, state = _network([c], [steps[i].start_beat], [ctx.start_beat], [hist[:i]], state)
            self._states[base + (tuple(steps[: i + 1]),)] = state
            if len(self._states) > STATE_CACHE:
                self._states.popitem(last=False)
        return state

    @torch.no_grad()
    def _grammar_or_model(self, ctx: SuggestContext) -> tuple[np.ndarray, np.ndarray, bool]:
        """(V,) probabilities of the next token from the model (or grammar), (V,) the allowed mask, neural or not."""
        c, neural = self._scorer(ctx)
        hist = ctx.history()
        if neural:
            threads = torch.get_num_threads()
            torch.set_num_threads(1)  # a step is a few tiny products: threads only add latency (see generate.py)
            try:
                logp, _ = c.logp(ctx.cursor_beat, ctx.start_beat, hist, self._state(c, ctx))
            finally:
                torch.set_num_threads(threads)
            mask, _ = c.constraints(ctx.cursor_beat, hist)
        else:
            mask, close = c.constraints(ctx.cursor_beat, hist)
            logp = c.combine(None, hist, mask, close)
        mask = mask.copy()
        mask[self.eod] = False  # the strip offers steps; a dance ends where its span does (or the user stops)
        p = np.where(mask & np.isfinite(logp), np.exp(logp), 0.0)
        return p, mask, neural

    def _passages(self, ctx: SuggestContext, mask: np.ndarray) -> tuple[np.ndarray, dict[str, _Passage], int]:
        """(V,) the passage votes' distribution, the first passage of each CAU, and the match length."""
        p = np.zeros(len(self.vocab))
        table = self.index.get(ctx.dance_type, {})
        seq = [sod(ctx.dance_type)] + ctx.history()
        for n in range(min(MAX_MATCH, len(seq)), 0, -1):
            found = [x for x in table.get(tuple(seq[-n:]), []) if mask[self.vocab.index[x.cau]]]
            if found:
                first: dict[str, _Passage] = {}
                for x in found:
                    tok = x.cau
                    p[self.vocab.index[tok]] += 1.0
                    first.setdefault(tok, x)
                return p / p.sum(), first, n
        return p, {}, 0

    def _recent(self, ctx: SuggestContext, mask: np.ndarray) -> np.ndarray:
        p = np.zeros(len(self.vocab))
        seen: list[str] = []
        for s in reversed(ctx.steps):
            if s.cau not in seen and s.cau in self.vocab.index:
                seen.append(s.cau)
            if len(seen) == RECENT_MAX:
                break
        for r, cau in enumerate(seen):
            if mask[self.vocab.index[cau]]:
                p[self.vocab.index[cau]] = 1.0 / (r + 1)
        return p / p.sum() if p.sum() > 0 else p

    # -- the entry points ----------------------------------------------------------------------------------------

    def distribution(self, ctx: SuggestContext) -> tuple[np.ndarray, np.ndarray, dict[str, _Passage], int]:
        """(V,) fused probabilities, (3, V) each source's weighted mass (model/grammar, passage, recent), the first
        passage of each retrieved CAU and the retrieval's match length."""
        trained = sorted({t for tok, t in self.vocab.dance_type.items() if t and not tok.startswith(SOD)})
        if ctx.dance_type not in trained:
            raise ValueError(f"the suggestions know dance types {trained}, not {ctx.dance_type!r}")
        if ctx.end_beat is not None and ctx.end_beat < ctx.cursor_beat:
            raise ValueError(f"the cursor (beat {ctx.cursor_beat}) is past the span's end (beat {ctx.end_beat})")
        pm, mask, _ = self._grammar_or_model(ctx)
        pp, first, n = self._passages(ctx, mask)
        pr = self._recent(ctx, mask)
        w = self.weights
        parts = np.stack([w.model * pm, w.passage * pp, w.recent * pr])  # (3, V)
        total = sum(wi for wi, pi in zip((w.model, w.passage, w.recent), (pm, pp, pr)) if pi.sum() > 0)
        fused = parts.sum(0) / total if total > 0 else parts.sum(0)
        return fused, parts, first, n

    def suggest(self, ctx: SuggestContext, k: int = 9) -> list[Suggestion]:
        """The ``k`` most likely next steps at the cursor, best first: tokens of ``ctx.dance_type`` (and the shared
        ones, NIL and the no-motion tokens) whose beats fit before ``ctx.end_beat``; each CAU once."""
        fused, parts, first, n = self.distribution(ctx)
        neural = self.run is not None and ctx.music is not None
        order = [int(i) for i in np.argsort(-fused, kind="stable") if fused[i] > 0][:k]
        out = []
        for i in order:
            tok = self.vocab.tokens[i]
            src = ("model" if neural else "grammar", "passage", "recent")[int(np.argmax(parts[:, i]))]
            x = first.get(tok)  # any retrieved CAU names its passage, whichever source weighs most
            out.append(
                Suggestion(
                    cau=tok,
                    n_beats=int(self.beats[i]),
                    score=float(fused[i]),
                    source=src,
                    passage_dance=x.dance if x else None,
                    passage_beat=x.beat if x else None,
                    match_steps=n if x else 0,
                )
            )
        return out

    def retrieve(self, ctx: SuggestContext, k: int = 9) -> list[Suggestion]:
        """The retrieval source alone: the steps that followed the longest matching expert passages, most voted
        first (ties: the earlier passage), each with its dance and beat."""
        _, mask, _ = self._grammar_or_model(ctx)
        p, first, n = self._passages(ctx, mask)
        order = [int(i) for i in np.argsort(-p, kind="stable") if p[i] > 0][:k]
        return [
            Suggestion(
                cau=self.vocab.tokens[i],
                n_beats=int(self.beats[i]),
                score=float(p[i]),
                source="passage",
                passage_dance=first[self.vocab.tokens[i]].dance,
                passage_beat=first[self.vocab.tokens[i]].beat,
                match_steps=n,
            )
            for i in order
        ]

    def iter_continuation(self, ctx: SuggestContext) -> Iterator[AcceptedStep]:
        """The greedy completion from the fused scorer, a step at a time, until the span is full or nothing fits
        (without an end beat it goes on: take what you need)."""
        while ctx.end_beat is None or ctx.cursor_beat < ctx.end_beat:
            top = self.suggest(ctx, k=1)
            if not top:
                return
            ctx = ctx.then(top[0].cau, top[0].n_beats)
            yield ctx.steps[-1]

    def continuation(self, ctx: SuggestContext, max_steps: int = 64) -> list[AcceptedStep]:
        """The best completion of the accepted steps up to the span's end (at most ``max_steps`` steps), greedy from
        the fused scorer; ask again after any change of the prefix."""
        out = []
        for s in self.iter_continuation(ctx):
            out.append(s)
            if len(out) >= max_steps:
                break
        return out


def suggest(ctx: SuggestContext, k: int = 9, *, suggester: Suggester) -> list[Suggestion]:
    """:meth:`Suggester.suggest`, as a function."""
    return suggester.suggest(ctx, k)


def continuation(ctx: SuggestContext, max_steps: int = 64, *, suggester: Suggester) -> list[AcceptedStep]:
    """:meth:`Suggester.continuation`, as a function."""
    return suggester.continuation(ctx, max_steps)
