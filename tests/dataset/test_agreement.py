"""Agreement between annotators: BLEU with CAU names kept whole, beats with the same CAU, per dance and over a dataset,
the CLI."""

from __future__ import annotations

import json

import pytest
from sacrebleu.metrics import BLEU

from choreo.cli import main
from choreo.dataset.agreement import agreement, beat_labels, beat_match, sequence_bleu
from choreo.dataset.annotation import new_dance
from choreo.dataset.choreography import StepSpec
from choreo.dataset.demo import DEMO_TRACKS, beat_times_s


def test_identical_sequences_agree_fully_and_disjoint_ones_not_at_all():
    a = ["W-1-1", "W-2-1", "W-3-1", "W-4-1", "NIL"]
    assert sequence_bleu(a, a) == pytest.approx(100.0)
    assert sequence_bleu(a, ["T-1-1", "T-2-1", "T-3-1"]) == 0.0
    assert sequence_bleu([], a) == 0.0


def test_cau_names_are_single_tokens():
    # The default 13a tokenizer splits 'W-1-3' at the hyphens and finds shared n-grams
    # between different CAUs; tokenize='none' does not.
    a, b = "W-1-3 W-2-3", "W-1-2 W-2-2"
    assert BLEU(tokenize="13a", effective_order=True).sentence_score(a, [b]).score > 0
    assert sequence_bleu(a.split(), b.split()) == 0.0


def test_bleu_is_the_mean_of_both_directions():
    a, b = ["W-1-1", "W-2-1", "W-3-1", "W-4-1"], ["W-1-1", "W-2-1", "W-3-1"]
    bleu = BLEU(tokenize="none", effective_order=True)
    want = 0.5 * (
        bleu.sentence_score(" ".join(a), [" ".join(b)]).score + bleu.sentence_score(" ".join(b), [" ".join(a)]).score
    )
    assert sequence_bleu(a, b) == pytest.approx(want)
    assert sequence_bleu(a, b) == pytest.approx(sequence_bleu(b, a))


@pytest.mark.parametrize(
    "a, b, shift, want",
    [
        (["A", "A", "B"], ["A", "A", "B"], 0, (3, 3)),
        (["A", "A", "B"], ["A", "B", "B"], 0, (2, 3)),
        (["A", "A"], ["A", "A", "C", "C"], 0, (2, 4)),  # beats only one dance covers count as disagreement
        (["N", "A", "A"], ["A", "A"], 1, (2, 3)),  # b starts one grid beat later
        ([], [], 0, (0, 0)),
    ],
)
def test_beat_match(a, b, shift, want):
    assert beat_match(a, b, shift) == want


def test_beat_labels_expand_steps():
    assert beat_labels(["W-1-1", "NIL"], [3, 1]) == ["W-1-1"] * 3 + ["NIL"]
    with pytest.raises(ValueError, match="at least 1 beat"):
        beat_labels(["W-1-1"], [0])


def _second_annotator(demo, name="Bo", specs=None):
    wt = DEMO_TRACKS[0]
    specs = specs or [StepSpec("NIL", 1)] * 3 + [StepSpec("W-0-1", 6), StepSpec("W-1-1", 3), StepSpec("W-3-1", 6)]
    return new_dance(demo, wt.track_id, name, beat_times_s(wt), 0, specs)


def test_agreement_over_the_demo(demo):
    assert agreement(demo.read_tables()).pairs == ()
    _second_annotator(demo)
    _second_annotator(demo, "model:choreonet")
    rep = agreement(demo.read_tables())
    assert len(rep.pairs) == 1 and rep.tracks_compared == 1
    p = rep.pairs[0]
    assert {p.annotator_a, p.annotator_b} == {"demo", "Bo"} and p.aligned_by == "grid"
    # demo (42 beats): NIL x3, W-0-1(6), W-1-1(3), W-2-1(3), W-3-1(6) from beat 15, ...
    # Bo (18 beats):   NIL x3, W-0-1(6), W-1-1(3), W-3-1(6) on beats 12-17: 3 + 6 + 3 + 3 (beats 15-17) agree
    assert (p.matching_beats, p.covered_beats) == (15, 42)
    assert p.beat_share == pytest.approx(15 / 42)
    assert 0 < p.bleu < 100 and rep.corpus_bleu is not None and 0 < rep.corpus_bleu < 100
    assert [d.pairs for d in rep.dances] == [1, 1]
    assert "tok:none" in rep.signature
    with_models = agreement(demo.read_tables(), include_models=True)
    assert len(with_models.pairs) == 3


def test_cli_agreement(demo, capsys):
    _second_annotator(demo)
    assert main(["agreement", str(demo.root), "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["pairs"]) == 1 and out["signature"].startswith("nrefs:1")
    assert main(["agreement", str(demo.root)]) == 0
    assert "corpus BLEU" in capsys.readouterr().out
    assert main(["agreement", str(demo.root / "nope")]) == 2
