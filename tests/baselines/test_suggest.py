"""Next-CAU suggestions: the sources, the span and type rules, the continuation, the simulated choreographer."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np
import pytest

from choreo.baselines.cau.data import EOD, NIL, PAD, SOD, Dance, Vocabulary, sod
from choreo.baselines.cau.simulate import (
    CONTINUATION_KEYS,
    PALETTE_ACTIONS,
    bootstrap,
    choose_weights_ngram,
    evaluate,
    palette_actions,
    simulate_dance,
)
from choreo.baselines.cau.suggest import AcceptedStep, FusionWeights, SuggestContext, Suggester, suggest
from choreo.dataset.records import DANCE_TYPES

# a vocabulary of Waltz CAUs A-D (2 beats), a 4-beat Waltz CAU L and a Tango CAU X
TOKENS = [PAD, SOD, EOD, NIL] + [sod(t) for t in DANCE_TYPES] + ["A", "B", "C", "D", "L", "X"]
VOCAB = Vocabulary(
    TOKENS,
    {t: None for t in (PAD, SOD, EOD, NIL)}
    | {sod(t): t for t in DANCE_TYPES}
    | dict.fromkeys("ABCDL", "W")
    | {"X": "T"},
    {t: 0 for t in TOKENS} | {NIL: 1} | dict.fromkeys("ABCDX", 2) | {"L": 4},
)


def dance(name: str, caus: str, dance_type: str = "W", start_beat: int | None = None) -> Dance:
    return Dance(
        name=name,
        choreography_id=name,
        revision=1,
        track_id=f"t-{name}",
        dance_type=dance_type,
        caus=list(caus),
        n_beats=[VOCAB.beats[c] for c in caus],
        start_beat=start_beat,
        start_s=0.0,
    )


# three Waltzes of one type: after A B, C followed twice and D once
CORPUS = [dance("d1", "ABC"), dance("d2", "ABD"), dance("d3", "ABC")]


def ctx(history: str, end_beat: int | None = 6, dance_type: str = "W") -> SuggestContext:
    steps, b = [], 0
    for c in history:
        steps.append(AcceptedStep(cau=c, start_beat=b, n_beats=VOCAB.beats[c]))
        b += VOCAB.beats[c]
    return SuggestContext(dance_type=dance_type, steps=steps, cursor_beat=b, end_beat=end_beat)


@pytest.fixture(scope="module")
def sg() -> Suggester:
    return Suggester.from_dances(VOCAB, CORPUS)


def test_the_grammar_ranks_what_followed_most(sg):
    assert suggest(ctx(""), suggester=sg)[0].cau == "A"
    assert suggest(ctx("A"), suggester=sg)[0].cau == "B"
    top = sg.suggest(ctx("AB"))
    assert [s.cau for s in top[:2]] == ["C", "D"] and top[0].source == "grammar"
    assert len({s.cau for s in top}) == len(top)  # each CAU once, across sources
    assert sum(s.score for s in sg.suggest(ctx("AB"), k=50)) == pytest.approx(1.0)


@pytest.mark.parametrize("history, end_beat", [("", 6), ("A", 6), ("AB", 6), ("AB", 8), ("ABC", 10), ("", None)])
def test_suggestions_keep_to_the_type_and_the_beats_left(sg, history, end_beat):
    c = ctx(history, end_beat)
    got = sg.suggest(c, k=20)
    assert got
    for s in got:
        assert VOCAB.dance_type[s.cau] in (None, "W") and s.cau != EOD, s
        if end_beat is not None:
            assert c.cursor_beat + s.n_beats <= end_beat, s
    # the 4-beat CAU fits only where 4 beats are left
    assert ("L" in {s.cau for s in got}) == (end_beat is None or end_beat - c.cursor_beat >= 4)


def test_a_type_the_suggester_does_not_know_is_refused(sg):
    with pytest.raises(ValueError, match="dance types"):
        sg.suggest(ctx("", dance_type="R"))


def test_retrieval_names_the_passage_its_dance_and_beat():
    corpus = [dance("w1", "ABCD", start_beat=3), dance("w2", "CDBA", start_beat=0)]
    sg = Suggester.from_dances(VOCAB, corpus, FusionWeights(model=0.0, passage=1.0, recent=0.0))
    # "B C" occurs in w1 only, followed by D at its grid beat 3 + 2 + 2 + 2 = 9; "SOD B C" matches nowhere
    hit = sg.retrieve(_at("BC"))
    assert [(s.cau, s.passage_dance, s.passage_beat, s.match_steps) for s in hit] == [("D", "w1", 9, 2)]
    top = sg.suggest(_at("BC"))[0]
    assert (top.cau, top.source, top.passage_dance, top.passage_beat) == ("D", "passage", "w1", 9)
    # an empty dance matches the openings: A (w1, beat 3) and C (w2, beat 0), one vote each
    opening = sg.retrieve(_at(""))
    assert {(s.cau, s.passage_dance, s.passage_beat, s.match_steps) for s in opening} == {
        ("A", "w1", 3, 1),
        ("C", "w2", 0, 1),
    }


def _at(history: str) -> SuggestContext:
    return ctx(history, end_beat=None)


def test_the_continuation_completes_the_span_and_stops_at_its_end(sg):
    steps = sg.continuation(ctx("", end_beat=6))
    assert [s.cau for s in steps] == ["A", "B", "C"] and [s.start_beat for s in steps] == [0, 2, 4]
    assert sg.continuation(ctx("A", end_beat=6)) == steps[1:]  # re-predicted from any prefix
    assert sg.continuation(ctx("ABC", end_beat=6)) == []  # a full span takes nothing more
    odd = sg.continuation(ctx("", end_beat=7))  # a beat left over that no 2-beat step fills
    assert sum(s.n_beats for s in odd) <= 7 and odd[-1].start_beat + odd[-1].n_beats <= 7
    assert len(sg.continuation(ctx("", end_beat=None), max_steps=5)) == 5


def test_the_palette_alone_takes_the_selectbox_for_every_step():
    d = dance("p", "ABA")
    assert PALETTE_ACTIONS == 4 and palette_actions(d, 0, 2) == (4, "palette")
    assert palette_actions(d, 2, 2) == (4, "palette")  # A again: no recent buttons in the palette
    assert palette_actions(d, 2, 4) == (5, "palette")  # beats other than its usual: one edit more


def test_the_simulated_choreographer_by_hand(sg):
    """The three dances rebuilt with the grammar fitted on them (the strip: 9 keys).

    A B C: ranks 1, 1, 1; the continuation from the empty dance is A B C (matches all 3): one accept, 1 action.
    A B D: ranks 1, 1, 2; the continuation A B C matches 2 steps: accept them (1), then D by its strip key (1): 2.
    Palette alone: 4 actions a step, 12 per dance.
    Hit rates over the 9 steps: @1 = 8/9 (D is second), @3 = @5 = @9 = 1.
    Actions: 1 + 2 + 1 = 4 with suggestions, 36 with the palette: ratio 1/9; per step 4/9 and 4.
    """
    traces = [simulate_dance(sg, d, None) for d in CORPUS]
    assert [t.ranks for t in traces] == [[1, 1, 1], [1, 1, 2], [1, 1, 1]]
    assert [t.run_length for t in traces] == [[3, 2, 1], [2, 1, 0], [3, 2, 1]]
    assert [t.how for t in traces] == [["accept:3"], ["accept:2", "strip"], ["accept:3"]]
    assert [(t.actions_suggest, t.actions_palette) for t in traces] == [(1, 12), (2, 12), (1, 12)]
    res = evaluate([(sg, CORPUS)], {}, seed=0, n_boot=200)
    assert res["hit_rate"] == pytest.approx({"1": 8 / 9, "3": 1.0, "5": 1.0, "9": 1.0})
    assert res["actions_ratio"] == pytest.approx(1 / 9)
    assert res["actions_per_step"] == pytest.approx({"suggest": 4 / 9, "palette": 4.0})
    assert res["shuffled_music"]["actions_ratio"] == pytest.approx(1 / 9)  # the grammar does not read the music
    assert set(res["by_type"]) == {"W"} and res["by_type"]["W"]["n_steps"] == 9
    lo, hi = res["ci95"]["actions_ratio"]
    assert 1 / 12 <= lo <= 1 / 9 <= hi <= 2 / 12  # resampled dances cost 1/12 or 2/12 each
    assert res["settings"]["bootstrap"] == {
        "resamples": 200,
        "seed": 0,
        "unit": "dance",
        "paired": True,
        "interval": "percentile",
    }
    json.dumps(res)  # what --format json prints


def test_a_long_match_takes_one_accept_per_nine_steps():
    """A B C D five times over (20 steps), the grammar fitted on it: the continuation matches every step, but
    Shift+L accepts at most 9: 9 + 9 + 2 steps, 3 actions; the palette alone: 4 for each of the 20 steps."""
    d = dance("long", "ABCD" * 5)
    t = simulate_dance(Suggester.from_dances(VOCAB, [d]), d, None)
    assert CONTINUATION_KEYS == 9 and max(t.run_length) == 9 and t.run_length[-3:] == [3, 2, 1]
    assert t.actions_suggest == 3 and sorted(t.how) == ["accept:2", "accept:9", "accept:9"]
    assert t.actions_palette == 80


# a vocabulary for the choice of fusion weights: Waltz CAUs A B C P Q R S (2 beats each)
PQ_TOKENS = [PAD, SOD, EOD, NIL] + [sod(t) for t in DANCE_TYPES] + list("ABCPQRS")
PQ_VOCAB = Vocabulary(
    PQ_TOKENS,
    {t: None for t in (PAD, SOD, EOD, NIL)} | {sod(t): t for t in DANCE_TYPES} | dict.fromkeys("ABCPQRS", "W"),
    {t: 0 for t in PQ_TOKENS} | {NIL: 1} | dict.fromkeys("ABCPQRS", 2),
)


def _pq(name: str, caus: str) -> Dance:
    return Dance(
        name=name,
        choreography_id=name,
        revision=1,
        track_id=f"t-{name}",
        dance_type="W",
        caus=list(caus),
        n_beats=[2] * len(caus),
        start_beat=None,
        start_s=0.0,
    )


def test_the_fusion_weights_are_chosen_on_the_training_dances_alone():
    """P A B C Q three times, R A B C S three times; leave-one-out inner folds (6 tracks, 6 folds).

    Held out P A B C Q: the grammar (order 4: it sees A B C, not P) learnt 2 Q and 3 S after A B C, so it ranks S
    first (Q ~0.4); the passages matching P A B C all go on with Q. Q comes first with passage weight 0.2 (0.8 * 0.4
    + 0.2 > 0.8 * 0.6), not with 0.1 (0.9 * 0.4 + 0.1 < 0.9 * 0.6), and the recent CAUs never come next. Each dance:
    its first CAU by a strip key (1: the other opening is more frequent, or the same), then with passage weight 0.2
    one accept of A B C and the end (1): 2 actions; with 0.1 or less the end needs its own key: 3. The palette:
    5 new CAUs, 20 actions. So 1/0/0, 0.9/0.1/0 and 0.8/0.1/0.1 score 3/20, 0.8/0.2/0 and 0.7/0.2/0.1 score 2/20,
    and the tie goes to the grid's earlier 0.8/0.2/0.
    """
    corpus = [_pq(f"p{i}", "PABCQ") for i in range(3)] + [_pq(f"r{i}", "RABCS") for i in range(3)]
    w, how = choose_weights_ngram(PQ_VOCAB, corpus, n_folds=6)
    assert w == FusionWeights(model=0.8, passage=0.2, recent=0.0)
    assert [x["actions_ratio"] for x in how["scores"]] == pytest.approx([0.15, 0.15, 0.1, 0.15, 0.1])
    assert how["chosen"] == {"model": 0.8, "passage": 0.2, "recent": 0.0} and "actions ratio" in how["by"]
    # four copies of one dance: every setting rebuilds it alike (1 accept of 5 steps: 1/20); the tie: the first
    same = [_pq(f"p{i}", "PABCQ") for i in range(4)]
    w, how = choose_weights_ngram(PQ_VOCAB, same, n_folds=4)
    assert w == FusionWeights(model=1.0, passage=0.0, recent=0.0)
    assert [x["actions_ratio"] for x in how["scores"]] == pytest.approx([0.05] * 5)
    w, how = choose_weights_ngram(PQ_VOCAB, same[:1], n_folds=4)  # one track: nothing to hold out
    assert w == FusionWeights() and how["scores"] == [] and "too few" in how["on"]


def test_the_bootstrap_is_seeded_and_paired(sg):
    traces = [simulate_dance(sg, d, None) for d in CORPUS]
    a, b = bootstrap(traces, traces, 100, seed=3), bootstrap(traces, traces, 100, seed=3)
    assert a == b and a["music_gain"]["actions_ratio"] == [0.0, 0.0]  # the same dances twice: no gain


def test_the_command_on_the_demo_with_the_grammar(demo, capsys):
    from choreo.cli import main

    assert main(["evaluate", "suggest", "--ngram", "--on", str(demo.root), "--folds", "2", "--format", "json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res) >= {"hit_rate", "actions_ratio", "shuffled_music", "by_type", "ci95", "settings"}
    assert set(res["hit_rate"]) == {"1", "3", "5", "9"} and 0 < res["actions_ratio"] <= 1.5
    assert res["settings"]["folds"]["n_folds"] == 2
    # one choice per outer fold on its training dances; the demo's two dances leave one per fold: the defaults
    chosen = res["settings"]["weight_choice"]
    assert [c["fold"] for c in chosen] == [0, 1] and all("too few" in c["on"] for c in chosen)
    assert [c["chosen"] for c in chosen] == res["settings"]["fusion_weights"] == [asdict(FusionWeights())] * 2
    assert main(["evaluate", "suggest", "--ngram", "--on", str(demo.root), "--folds", "2"]) == 0
    assert "all" in capsys.readouterr().out
    assert main(["evaluate", "suggest", "--ngram"]) == 2  # a usage error
    assert "--on DS" in capsys.readouterr().err


@pytest.mark.slow
def test_a_tiny_choreonet_run_suggests_from_the_model(demo, tmp_path, capsys):
    from choreo.baselines.cau.data import load_corpus
    from choreo.baselines.cau.train import TrainConfig, save_run, train
    from choreo.cli import main
    from choreo.dataset.music.pipeline import run_features

    run_features(demo, workers=1)
    run, _ = train(demo, TrainConfig(model="choreonet", epochs=2, patience=100, n_test=1, seed=0))
    dances, music, _ = load_corpus(demo, run.vocab)
    sg = Suggester.from_run(run, dances)
    d = next(x for x in dances if x.has_music)
    b = d.step_beats()
    c = SuggestContext(
        dance_type=d.dance_type,
        steps=[AcceptedStep(cau=x, start_beat=int(s), n_beats=n) for x, s, n in zip(d.caus[:2], b, d.n_beats)],
        cursor_beat=int(b[2]),
        end_beat=int(b[-1]),
        track_id=d.track_id,
        music=music[d.track_id],
    )
    got = sg.suggest(c)
    assert got and "model" in {s.source for s in got}
    assert all(run.vocab.dance_type[s.cau] in (None, d.dance_type) and int(b[2]) + s.n_beats <= b[-1] for s in got)
    # the same prefix again reads the cached decoder state: the same answer
    assert [s.cau for s in sg.suggest(c)] == [s.cau for s in got]
    blind = sg.suggest(SuggestContext(dance_type=d.dance_type, steps=c.steps, cursor_beat=c.cursor_beat))
    assert blind[0].source in ("grammar", "passage", "recent")  # no music: the network is not asked
    cont = sg.continuation(c)
    assert cont and cont[-1].start_beat + cont[-1].n_beats <= b[-1]
    save_run(run, tmp_path / "run")
    assert main(["evaluate", "suggest", str(tmp_path / "run"), "--format", "json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["settings"]["music_read"] is True and res["n_dances"] >= 1
    assert set(res["shuffled_music"]) == {"hit_rate", "actions_per_step", "actions_ratio"}
    assert np.isfinite(res["actions_ratio"])
