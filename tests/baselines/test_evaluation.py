"""The evaluation: teacher-forced scoring, the paired bootstrap, timing and repetition, `choreo evaluate cau --on`.

Figures are worked by hand on tiny cases: a four-step dance, two or three dances to resample.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from choreo.baselines.cau.data import EOD, NIL, Dance, Split, TrackMusic, Vocabulary, sod
from choreo.baselines.cau.evaluation import Scored, score_dance, summarise, teacher_forced, without_music
from choreo.baselines.cau.metrics import (
    accuracy_from_statistics,
    bar_phase_distance,
    bleu_from_statistics,
    bleu_scores,
    bleu_statistics,
    distinct_ngram_share,
    edit_distance,
    edit_rate,
    longest_loop,
    paired_bootstrap,
)
from choreo.baselines.cau.ngram import NgramConfig, NgramModel
from choreo.baselines.cau.train import Run, TrainConfig

A, B, C = "W-1-1", "W-2-1", "W-3-1"
VOCAB = Vocabulary(
    [sod("W"), EOD, NIL, A, B, C],
    {sod("W"): None, EOD: None, NIL: None, A: "W", B: "W", C: "W"},
    {sod("W"): 0, EOD: 0, NIL: 1, A: 2, B: 2, C: 2},
)
MUSIC = TrackMusic(
    "W-1",
    np.arange(64) * 0.5,
    (np.arange(64) % 3) + 1,  # a waltz: 3 beats to the bar, beat 0 a downbeat
    3,
    np.zeros((16, 1000), np.float32),
)


def _dance(caus: list[str], start_beat: int = 3, name: str = "D") -> Dance:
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


@pytest.fixture(scope="module")
def grammar_run() -> Run:
    """An n-gram that learnt one Waltz, A B C A B C: after A comes B, after B comes C, after A B C comes A."""
    model = NgramModel(NgramConfig(), VOCAB.tokens).fit([_dance([A, B, C, A, B, C], name="TRAIN")])
    return Run(
        model=model,
        model_config=NgramConfig(),
        train_config=TrainConfig(model="ngram"),
        vocab=VOCAB,
        split=Split([], [], [], 0),
        tempo={},
        manifest_checksum="",
    )


def test_teacher_forcing_predicts_each_step_from_the_expert_s_steps(grammar_run):
    """Expert A B B C. Step by step, from the expert's steps before it: SOD -> A (right), A -> B (right),
    A B -> C (the expert danced B), A B B -> C (B is followed by C; right). Left to its own steps the grammar would
    dance A B C A: the last prediction shows it read the expert's B, not its own C."""
    g = teacher_forced(grammar_run, _dance([A, B, B, C]), MUSIC)
    assert g.tokens == [A, B, C, C]
    assert g.start_beats == [3, 5, 7, 9] and g.n_beats == [2, 2, 2, 2] and g.start_beat == 3
    s = score_dance(grammar_run, _dance([A, B, B, C]), MUSIC, "teacher_forced")
    assert s.correct == 3 and s.hyp_phases == [0, 2, 1, 0] and s.ref_phases == s.hyp_phases
    # BLEU-4 of A B C C against A B B C: precisions 3/4, 2/3, 0/2 and 0/1; sacrebleu's exp smoothing makes the
    # two zeros 1/(2*2) and 1/(4*1); equal lengths, no brevity penalty: (3/4 * 2/3 * 1/4 * 1/4) ** (1/4)
    want = (3 / 4 * 2 / 3 * 1 / 4 * 1 / 4) ** 0.25
    assert bleu_scores([s.hyp], [s.ref])[0][4] == pytest.approx(want)
    res = summarise({"teacher_forced": {"own": [s], "other": [], "none": []}}, n_resamples=50)
    assert res["bleu4"]["teacher_forced"] == pytest.approx(want)
    assert res["ci95"]["teacher_forced"] == pytest.approx([want, want])  # one dance: every resample is it
    assert res["accuracy"]["teacher_forced"] == 0.75
    # with waits: three NILs before the start on both sides, matched NIL for NIL
    assert res["bleu4_waits"]["teacher_forced"] > want
    assert res["controls"]["teacher_forced"] == {}  # no control was scored


def test_teacher_forcing_never_ends_the_dance_and_keeps_to_the_span(grammar_run):
    """After A B C the grammar's two continuations are A and EOD; the expert goes on, so A. The last step of the
    span also weighs how likely the grammar ends a dance after it, as generation in a span does: after A B C A the
    grammar never saw an end, after A B C C it backs off to C, which ended its dance, so C."""
    assert teacher_forced(grammar_run, _dance([A, B, C, A, B]), MUSIC).tokens[:4] == [A, B, C, A]
    assert teacher_forced(grammar_run, _dance([A, B, C, A]), MUSIC).tokens == [A, B, C, C]
    with pytest.raises(ValueError, match="beat grid"):
        teacher_forced(grammar_run, replace(_dance([A]), start_beat=None), MUSIC)


def test_a_music_blind_model_is_left_as_it_is(grammar_run):
    assert without_music(grammar_run.model) is grammar_run.model


def _acc(rows: list[tuple[int, int]]) -> np.ndarray:
    return np.array(rows, dtype=np.int64)


def test_paired_bootstrap_by_hand():
    """Two dances of 2 steps; A gets dance 0 right and dance 1 wrong, B both wrong: A - B = 0.5. A resample of two
    dances is dance 0 twice (1/4 of the draws: A - B = 1), once each (1/2: 0.5) or dance 1 twice (1/4: 0), so the
    95 % interval runs from 0 to 1."""
    a, b = _acc([(2, 2), (0, 2)]), _acc([(0, 2), (0, 2)])
    p = paired_bootstrap(a, b, accuracy_from_statistics, n_resamples=2000, seed=1)
    assert (p.a, p.b, p.diff, p.n_dances) == (0.5, 0.0, 0.5, 2)
    assert p.diff_ci95 == (0.0, 1.0) and p.a_ci95 == (0.0, 1.0) and p.b_ci95 == (0.0, 0.0)
    assert paired_bootstrap(a, b, accuracy_from_statistics, n_resamples=2000, seed=1) == p  # seeded
    # paired: the same draws on both sides, so a system against itself differs by exactly 0 in every resample
    same = paired_bootstrap(a, a, accuracy_from_statistics, n_resamples=500, seed=0)
    assert same.diff_ci95 == (0.0, 0.0) and same.a_ci95 == (0.0, 1.0)


def test_paired_bootstrap_of_bleu_sums_sacrebleu_s_statistics():
    hyp = [[A, B, C, C], [A, B, C, A], [C, C, B, A]]
    ref = [[A, B, B, C], [A, B, C, A], [B, C, B, A]]
    s = bleu_statistics(hyp, ref)
    assert s.shape == (3, 10)
    # hypothesis and reference lengths, then matched 1..4-grams, then the hypothesis' 1..4-grams
    assert s[0].tolist() == [4, 4, 3, 2, 0, 0, 4, 3, 2, 1]
    assert bleu_from_statistics(s.sum(0)) == pytest.approx(bleu_scores(hyp, ref)[0][4])
    p = paired_bootstrap(s, bleu_statistics(ref, ref), n_resamples=300, seed=0)
    # against the references themselves: never ahead, behind unless a resample holds only the dance it got right
    assert p.b == pytest.approx(1.0) and p.diff < 0 and p.diff_ci95[0] < 0 and p.diff_ci95[1] == pytest.approx(0)
    with pytest.raises(ValueError, match="one shape"):
        paired_bootstrap(s, s[:2])
    with pytest.raises(ValueError, match="pair up"):
        bleu_statistics(hyp, ref[:2])


@pytest.mark.parametrize(
    "seq, loop",
    [
        ("", 0),
        ("A B C D", 0),
        ("A A", 2),  # period 1, twice
        ("A B A B A", 5),  # period 2, two and a half times
        ("C A B A B D", 4),
        ("A B C A B C A B C", 9),
        ("A B C D A B C", 0),  # a cycle of 4 comes back, but not whole
    ],
)
def test_longest_loop(seq, loop):
    assert longest_loop(seq.split()) == loop


def test_repetition_and_edit_distance_by_hand():
    assert distinct_ngram_share("A B C D A B C D".split()) == 4 / 5  # ABCD BCDA CDAB DABC ABCD
    assert math.isnan(distinct_ngram_share("A B C".split()))
    assert edit_distance(list("kitten"), list("sitting")) == 3
    assert edit_distance([], ["A", "B"]) == 2 and edit_distance(["A"], ["A"]) == 0
    assert edit_rate([["A", "B"], ["C"]], [["A", "C"], ["C", "D"]]) == 2 / 4


def test_bar_phase_distance_by_hand():
    # expert on the downbeat each time; generated half on beat 2: half the mass moved
    assert bar_phase_distance([0, 1, 0, 1], [0, 0, 0], 3) == 0.5
    assert bar_phase_distance([0, 1, 2], [0, 1, 2], 3) == 0.0
    assert math.isnan(bar_phase_distance([], [0], 3))


def _scored(name: str, hyp: list[str], ref: list[str], start: int = 0) -> Scored:
    on = [start + 2 * i for i in range(len(ref))]
    return Scored(
        dance=name,
        dance_type="W",
        track_id=name,
        read_track=name,
        hyp=hyp,
        ref=ref,
        hyp_start_beat=start,
        hyp_onsets=[start + 2 * i for i in range(len(hyp))],
        ref_onsets=on,
        hyp_end_beat=start + 2 * len(hyp),
        ref_end_beat=start + 2 * len(ref),
        hyp_phases=[b % 3 for b in range(start, start + 2 * len(hyp), 2)],
        ref_phases=[b % 3 for b in on],
        beats_per_bar=3,
    )


def test_controls_are_paired_differences_on_the_same_dances():
    own = [_scored("a", [A, B, C, A], [A, B, C, A]), _scored("b", [A, B], [A, B])]
    blind = [_scored("a", [C, C, C, C], [A, B, C, A]), _scored("b", [A, B], [A, B])]
    res = summarise({"span": {"own": own, "other": own, "none": blind}}, n_resamples=200)
    ctl = res["controls"]["span"]
    assert ctl["other_music"]["steps"]["diff"] == 0.0 and ctl["other_music"]["steps"]["diff_ci95"] == [0.0, 0.0]
    assert ctl["other_music"]["own_music_kept"] == 2  # the "other" side read each dance's own track
    assert ctl["no_music"]["steps"]["a"] == pytest.approx(1.0) and ctl["no_music"]["steps"]["diff"] > 0
    assert res["settings"]["bootstrap"]["resamples"] == 200 and res["settings"]["bootstrap"]["seed"] == 0
    t = res["timing"]["span"]["W"]
    assert t["start_error_beats"] == 0 and t["length_ratio"] == 1.0 and t["edit_rate"] == 0.0
    with pytest.raises(ValueError, match="same dances"):
        summarise({"span": {"own": own, "other": own[::-1], "none": []}})


def test_timing_of_a_late_short_dance():
    """The expert starts on beat 0 and dances 4 steps (8 beats); the generated dance starts on beat 3 with 2
    steps: start error 3, end error |7 - 8| = 1, length ratio 4/8; its onsets 3, 5 sit on bar positions 0 and 2."""
    s = replace(
        _scored("a", [A, B], [A, B, C, A]), hyp_start_beat=3, hyp_onsets=[3, 5], hyp_end_beat=7, hyp_phases=[0, 2]
    )
    t = summarise({"free": {"own": [s], "other": [], "none": []}}, n_resamples=10)["timing"]["free"]["all"]
    assert (t["start_error_beats"], t["end_error_beats"], t["length_ratio"]) == (3, 1, 0.5)
    assert t["downbeat_share"] == [0.5, 0.5] and t["edit_rate"] == 0.5  # expert 0 2 1 0: two on the downbeat


@pytest.fixture(scope="module")
def demo_runs(tmp_path_factory):
    """The demo with features, a tiny ChoreoNet run and an n-gram run on it (one held-out track each)."""
    from choreo.baselines.cau.train import save_run, train
    from choreo.dataset.demo import build_demo
    from choreo.dataset.music.pipeline import run_features
    from choreo.dataset.store import Dataset

    root = tmp_path_factory.mktemp("evaluation")
    run_features(build_demo(root / "ds"), workers=1)
    ds = Dataset.open(root / "ds")
    for model in ("choreonet", "ngram"):
        run, _ = train(ds, TrainConfig(model=model, epochs=2, patience=100, n_test=1, seed=0))
        save_run(run, root / model)
    return root


@pytest.mark.slow
def test_evaluate_a_run_on_a_dataset_from_the_command_line(demo_runs, capsys):
    from choreo.cli import main

    ds = str(demo_runs / "ds")
    args = ["evaluate", "cau", str(demo_runs / "choreonet"), "--on", ds, "--resamples", "50", "--format", "json"]
    assert main(args) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["bleu4"]) == set(res["ci95"]) == {"free", "span", "steps", "teacher_forced"}
    assert all(lo <= res["bleu4"][p] <= hi for p, (lo, hi) in res["ci95"].items())
    # a ChoreoNet run reads the music: both controls, and its own n-gram as the floor, in every protocol
    assert all(set(c) == {"other_music", "no_music", "ngram"} for c in res["controls"].values())
    assert 0 <= res["accuracy"]["teacher_forced"] <= 1 and 0 <= res["accuracy"]["ngram"] <= 1
    assert res["settings"]["bootstrap"]["resamples"] == 50 and "tok:none" in res["settings"]["bleu"]
    # the run's own dataset: only the dances of its held-out track are held out for it
    assert res["n_dances"] == 1 and any("trained on them" in n for n in res["notes"])
    assert {"start_error_beats", "end_error_beats", "bar_phase_distance", "edit_rate"} <= set(
        res["timing"]["free"]["all"]
    )
    assert main(["evaluate", "cau", str(demo_runs / "ngram"), "--on", ds, "--resamples", "20"]) == 0
    out = capsys.readouterr().out
    assert "| teacher_forced |" in out and "other_music" not in out  # the n-gram is music-blind: no controls


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, message",
    [
        (["{run}", "{run}", "--on", "{ds}"], "scores one run"),
        (["{root}/missing", "--on", "{ds}"], "not a run directory"),
        (["{run}", "--on", "{root}/missing"], "no such dataset"),
        (["{run}", "--on", "{ds}", "--predictions", "{root}"], "scores one run"),
    ],
)
def test_bad_input_exits_2_with_a_message(demo_runs, capsys, args, message):
    from choreo.cli import main

    fill = {"run": str(demo_runs / "choreonet"), "ds": str(demo_runs / "ds"), "root": str(demo_runs)}
    assert main(["evaluate", "cau", *[a.format(**fill) for a in args]]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.slow
def test_a_dataset_with_no_dance_held_out_for_the_run_exits_2(demo_runs, tmp_path, capsys):
    """Scored on its own dataset with every track trained on, nothing is left to score."""
    import shutil

    from choreo.baselines.cau.train import load_run, save_run
    from choreo.cli import main

    run = load_run(demo_runs / "ngram")
    run.split.train = run.split.train + run.split.test
    save_run(run, tmp_path / "run")
    assert main(["evaluate", "cau", str(tmp_path / "run"), "--on", str(demo_runs / "ds")]) == 2
    assert "no dance to score the run on" in capsys.readouterr().err
    shutil.rmtree(tmp_path / "run")


def _outcome(hyp: list[str], ref: list[str]):
    from choreo.baselines.cau.metrics import DanceOutcome

    return DanceOutcome("W", hyp, ref, 0, 0, 2 * len(hyp), 2 * len(ref), ["W"] * len(hyp))


def _comparison(old: list, new: list):
    from choreo.baselines.cau.retrain import Comparison

    met = {"span": {"bleu4_steps": 0.0}}
    return Comparison([f"D{i}" for i in range(len(old))], met, met, 0.0, outcomes={"old": old, "new": new})


RIGHT = [A, B, C, A, B]
WRONG = [C, C, C, C, C]


@pytest.mark.parametrize(
    "old, new, passes, why",
    [
        # the same dances danced the same: +0.000 with a point interval
        ([RIGHT, RIGHT], [RIGHT, RIGHT], True, "+0.000, 95 % interval [+0.000, +0.000]"),
        # every dance lost: every resample is worse, far beyond the margin
        ([RIGHT] * 3, [WRONG] * 3, False, "a regression"),
        # one of two dances lost (its one C still matches): a bare drop of 0.477, far beyond the margin, but a
        # resample of the kept dance alone is no worse, so the interval reaches 0: not called a regression. Its low
        # end is the lost dance drawn twice: 2/10 unigrams, then smoothed 1/(2*8), 1/(4*6), 1/(8*4): 0.064 - 1
        ([RIGHT, RIGHT], [RIGHT, WRONG], True, "-0.477, 95 % interval [-0.936, +0.000]"),
    ],
)
def test_the_retrain_gate_decides_on_the_paired_interval(old, new, passes, why):
    from choreo.baselines.cau.retrain import gate

    cmp = _comparison([_outcome(o, RIGHT) for o in old], [_outcome(n, RIGHT) for n in new])
    ok, text = gate(cmp, 0.02, n_resamples=400)
    assert ok is passes and why in text and "400 resamples" in text


def test_the_gate_refuses_a_comparison_without_outcomes():
    from choreo.baselines.cau.retrain import gate

    with pytest.raises(ValueError, match="outcomes"):
        gate(_comparison([], []), 0.02)
