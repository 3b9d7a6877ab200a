"""Free generation's timing priors and repeat limit (choreo.baselines.cau.priors), worked by hand on tiny cases:
a Waltz grammar of three 2-beat CAUs, a 64-beat track, and a stand-in network whose start and end heads score
what the test says."""

from __future__ import annotations

import inspect
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from choreo.baselines.cau import predict
from choreo.baselines.cau.data import EOD, NIL, Dance, Split, TrackMusic, Vocabulary, sod
from choreo.baselines.cau.generate import Bounds, free_span, generate
from choreo.baselines.cau.metrics import distinct_ngram_share
from choreo.baselines.cau.ngram import NgramConfig, NgramModel
from choreo.baselines.cau.priors import (
    DEFAULT_TIMING,
    NO_TIMING,
    TimingPrior,
    TimingSettings,
    most_repeats,
    repeat_blocked,
)
from choreo.baselines.cau.train import Run, TrainConfig

A, B, C = "W-1-1", "W-2-1", "W-3-1"
VOCAB = Vocabulary(
    [sod("W"), EOD, NIL, A, B, C],
    {sod("W"): None, EOD: None, NIL: None, A: "W", B: "W", C: "W"},
    {sod("W"): 0, EOD: 0, NIL: 1, A: 2, B: 2, C: 2},
)
MUSIC = TrackMusic("W-1", np.arange(64) * 0.5, (np.arange(64) % 3) + 1, 3, np.zeros((16, 640), np.float32))  # 32 s


def _dance(caus: list[str], start_beat: int, name: str) -> Dance:
    return Dance(
        name=name,
        choreography_id=name,
        revision=1,
        track_id="W-1",
        dance_type="W",
        caus=caus,
        n_beats=[2] * len(caus),
        start_beat=start_beat,
        start_s=start_beat * 0.5,
    )


def _grammar(seqs: list[list[str]], starts: list[int]) -> NgramModel:
    return NgramModel(NgramConfig(), VOCAB.tokens).fit(
        [_dance(s, b, f"D{i}") for i, (s, b) in enumerate(zip(seqs, starts))]
    )


# three training Waltzes of 6 beats (3 steps), two of them starting on beat 4: the type starts on 4, lasts 6 beats
GRAMMAR = _grammar([[A, B, C], [B, C, A], [C, A, B]], [4, 4, 9])


class Heads:
    """A stand-in network: its start head scores the first 8 beats ``start``, its end head ``end`` (the beats since
    the start, 0..15); no decoder (only the start and end are asked of it)."""

    def __init__(self, start: list[float], end: list[float]):
        self.cfg = SimpleNamespace(use_music=True, start_beats=8, end_beats=16)
        self._start, self._end = torch.tensor([start]), torch.tensor([end])

    def encoder(self, features):
        return torch.zeros(1, 1, 1)

    def start_logits(self, enc, times, bar, type_idx, valid):
        return self._start.masked_fill(~valid, float("-inf"))

    def end_logits(self, enc, times, bar, elapsed, type_idx, valid, track_end_s):
        return self._end.masked_fill(~valid, float("-inf"))


def test_the_prior_learns_start_length_and_repeats_from_the_grammar():
    p = TimingPrior.from_ngram(GRAMMAR, VOCAB)
    assert p.start_beat == {"W": 4}
    assert p.lengths_beats == {"W": [6, 6, 6]}
    assert p.max_repeats == {"W": 0}  # no 4-gram at all in a 3-step dance
    assert p.repeat_limit("W") == 1  # so a 4-gram may occur once: never repeated
    assert int(np.argmax(p.length_logp("W", 64))) == 6
    # Laplace of scale 4 around beat 4: beat 0 and beat 8 are 1 nat below beat 4
    lp = p.start_logp("W", 9)
    assert lp[4] - lp[0] == pytest.approx(1.0) and lp[4] - lp[8] == pytest.approx(1.0)
    assert np.exp(lp).sum() == pytest.approx(1.0)


@pytest.mark.parametrize(
    "weight, start",
    [
        (0.0, 0),  # the head alone: its 0.9 at beat 0
        (0.5, 0),  # beat 0: 0.9 - 0.5 * 1 = 0.4 > beat 4: 0
        (1.0, 4),  # beat 0: 0.9 - 1 * 1 = -0.1 < beat 4: 0
    ],
)
def test_the_start_prior_moves_the_start_head_as_computed_by_hand(weight, start):
    heads = Heads([0.9] + [0.0] * 7, [0.0] * 16)
    s, _ = free_span(heads, VOCAB, MUSIC, "W", lm=GRAMMAR, timing=TimingSettings(start_weight=weight))
    assert s == start


@pytest.mark.parametrize(
    "bump, weight, length",
    [
        (2.0, 0.0, 10),  # the head alone: its bump 10 beats after the start
        # the prior's 6 beats: 10 is log(10/6) / 0.15 = 3.4 bandwidths off, over 5 nats below 6; the bump is 2
        (2.0, 1.0, 6),
        (20.0, 1.0, 10),  # a head that sure outweighs the prior
    ],
)
def test_the_length_prior_moves_the_end_head_as_computed_by_hand(bump, weight, length):
    end = [float("-inf")] + [0.0] * 15
    end[10] = bump
    heads = Heads([1.0] + [0.0] * 7, end)
    s, e = free_span(heads, VOCAB, MUSIC, "W", lm=GRAMMAR, timing=TimingSettings(end_weight=weight))
    assert (s, e - s) == (0, length)


def test_the_ngram_takes_the_priors_start_and_length_and_fills_the_span():
    assert free_span(GRAMMAR, VOCAB, MUSIC, "W") == (4, None)  # without the prior it ends by EOD
    g = generate(GRAMMAR, VOCAB, MUSIC, "W", timing=TimingSettings(end_weight=1.0))
    assert (g.start_beat, g.total_beats, g.ended_by) == (4, 6, "span full")
    assert len(g.tokens) == 3


def test_a_type_whose_dances_outlast_the_grid_may_outlast_it():
    long = _grammar([[A, B, C] * 17], [0])  # 51 steps, 102 beats, on a 64-beat track
    assert free_span(long, VOCAB, MUSIC, "W", timing=TimingSettings(end_weight=1.0)) == (0, 102)


def test_repeat_blocked_by_hand():
    h = [A, B, C, A, B, C, A, B]  # 4-grams: ABCA twice, BCAB twice, CABC once; the tail is C A B
    assert most_repeats(h) == 2
    assert repeat_blocked(h, [A, B, C], limit=1).tolist() == [False, False, True]  # C would make CABC twice
    assert repeat_blocked(h, [A, B, C], limit=2).tolist() == [False, False, False]
    assert repeat_blocked([A, B], [A, B, C], limit=1).tolist() == [False, False, False]  # no 4-gram yet


def test_the_repeat_limit_stops_the_grammar_cycling():
    cycling = _grammar([[A, B, C, A, B, C]], [0])  # no 4-gram twice in training: the limit is 1
    span = Bounds(start_beat=0, end_beat=24)  # 12 steps
    free_run = generate(cycling, VOCAB, MUSIC, "W", bounds=span)
    limited = generate(cycling, VOCAB, MUSIC, "W", bounds=span, timing=TimingSettings(limit_repeats=True))
    assert free_run.tokens[:6] == [A, B, C, A, B, C] and distinct_ngram_share(free_run.tokens) < 0.5
    assert len(limited.tokens) == 12 and distinct_ngram_share(limited.tokens) == 1.0


def test_the_repeat_limit_lets_a_type_repeat_as_often_as_its_training_dances():
    tango_like = _grammar([[A, B, C] * 4], [0])  # A B C A repeats 3 times in training
    assert TimingPrior.from_ngram(tango_like, VOCAB).repeat_limit("W") == 3
    g = generate(
        tango_like,
        VOCAB,
        MUSIC,
        "W",
        bounds=Bounds(start_beat=0, n_steps=12),
        timing=TimingSettings(limit_repeats=True),
    )
    assert most_repeats(g.tokens) <= 3


def test_predict_decodes_with_the_frozen_default(monkeypatch):
    for fn in (predict.predict_music, predict.predict_file):
        assert inspect.signature(fn).parameters["timing"].default is DEFAULT_TIMING
    assert DEFAULT_TIMING != NO_TIMING  # the priors are on where a choreographer asks for a dance
    seen = {}

    def fake_generate(*args, **kwargs):
        seen.update(kwargs)
        return generate(GRAMMAR, VOCAB, MUSIC, "W", timing=kwargs["timing"])

    monkeypatch.setattr(predict, "generate", fake_generate)
    run = Run(
        model=GRAMMAR,
        model_config=NgramConfig(),
        train_config=TrainConfig(model="ngram"),
        vocab=VOCAB,
        split=Split([], [], [], 0, dance_types=["W"]),
        tempo={},
        manifest_checksum="",
    )
    _, settings = predict.predict_music(run, MUSIC, "W")
    assert seen["timing"] is DEFAULT_TIMING
    assert DEFAULT_TIMING.describe() in settings
