"""CAU prediction: vocabulary and data, a tiny CPU training run, generation rules, BLEU, commands."""

from __future__ import annotations

import json
import math
import os
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch
from sacrebleu.metrics import BLEU

from choreo.baselines.cau.data import (
    EOD,
    FEATURE_FPS,
    N_CHANNELS,
    NIL,
    Dance,
    build_vocabulary,
    fold_assignment,
    load_corpus,
    split_tracks,
)
from choreo.baselines.cau.generate import DECODING_METHODS, DEFAULT_METHOD, Bounds, Generated, generate, mbr_choice
from choreo.baselines.cau.metrics import (
    DanceOutcome,
    bleu_scores,
    dance_metrics,
    length_ratio,
    nonempty_share,
    seen_ngram_ceiling,
    start_error_beats,
    type_share,
)
from choreo.baselines.cau.ngram import NgramConfig, NgramModel
from choreo.baselines.cau.train import TrainConfig, load_run, save_run, train
from choreo.cli import main
from choreo.dataset.music.pipeline import run_features
from choreo.dataset.store import DatasetError

pytestmark = pytest.mark.slow  # training, clusters, servers or pipelines: minutes in all


@pytest.fixture(scope="module")
def featured(tmp_path_factory):
    """The demo dataset with its features computed once."""
    from choreo.dataset.demo import build_demo
    from choreo.dataset.store import Dataset

    root = tmp_path_factory.mktemp("cau") / "ds"
    ds = build_demo(root)
    run_features(ds, workers=1)
    return Dataset.open(root)


def test_vocabulary_and_corpus(featured):
    v = build_vocabulary(featured)
    assert v.tokens[:4] == ["<pad>", "SOD", "EOD", "NIL"] and {"W-0-1", "C-3-1"} <= set(v.tokens)
    assert "HOLD" not in v.tokens  # declared but used by no demo dance, so it has no beats to advance by
    assert v.beats["NIL"] == 1 and v.beats["W-0-1"] == 6 and v.beats["C-0-1"] == 8
    dances, music, skipped = load_corpus(featured, v)
    w = next(d for d in dances if d.name == "DEMO_W_1")
    # the dance's three opening NIL waits become its start: grid beat 3, then the CAUs
    assert w.start_beat == 3 and w.caus[0] == "W-0-1" and NIL not in w.caus
    assert w.with_waits()[:4] == [NIL, NIL, NIL, "W-0-1"] and w.steps_only() == w.caus
    assert list(w.step_beats()[:3]) == [3, 9, 12] and w.step_beats()[-1] == 3 + w.total_beats
    m = music["demo-waltz"]
    assert m.features.shape == (N_CHANNELS, pytest.approx(40.0 * FEATURE_FPS, abs=FEATURE_FPS))
    np.testing.assert_allclose(np.diff(m.grid_s[:4]), 60 / 90, atol=0.02)  # steps sit on the detected beats
    assert {m.bar_position(b) for b in range(12)} == {0, 1, 2}  # 3/4 from the downbeat tracker


def test_allowed_tokens_follow_the_dance_type(featured):
    v = build_vocabulary(featured)
    allowed = {t for t, ok in zip(v.tokens, v.allowed("W")) if ok}
    assert (
        "W-1-1" in allowed and "NIL" in allowed and "EOD" in allowed and "C-1-1" not in allowed and "SOD" not in allowed
    )
    assert not any(t.startswith("SOD") for t in allowed)


@pytest.mark.parametrize("n, folds, fold", [(47, None, None), (47, 5, 0), (47, 5, 4), (6, None, None)])
def test_splits_never_share_a_track(n, folds, fold):
    ids = {f"t{i}": "CRTW"[i % 4] for i in range(n)}
    s = split_tracks(ids, seed=3, n_test=2 if n < 10 else 5, n_folds=folds, fold=fold)
    assert not (set(s.train) & set(s.test)) and not (set(s.valid) & set(s.test)) and not (set(s.train) & set(s.valid))
    assert sorted(s.train + s.valid + s.test) == sorted(ids)
    assert split_tracks(ids, seed=3, n_test=2 if n < 10 else 5, n_folds=folds, fold=fold) == s


def test_folds_cover_every_track_once_and_every_type():
    ids = {f"t{i}": "CRTW"[i % 4] for i in range(47)}
    tests = [t for k in range(5) for t in split_tracks(ids, 1, n_folds=5, fold=k).test]
    assert sorted(tests) == sorted(ids)
    folds = fold_assignment(ids, 5, 1)
    for k in range(5):  # stratified: 11-12 tracks of a type spread 2-3 per fold
        per_type = Counter(ids[t] for t, f in folds.items() if f == k)
        assert set(per_type) == set("CRTW") and all(2 <= c <= 3 for c in per_type.values())
    assert fold_assignment(ids, 5, 2) != folds and fold_assignment(ids, 5, 1) == folds


@pytest.mark.parametrize("model", ["choreonet", "nonrecurrent", "onetoone"])
def test_tiny_training_lowers_the_loss_and_reproduces(featured, model):
    cfg = TrainConfig(model=model, epochs=8, patience=100, n_test=0, seed=7)
    run, _ = train(featured, cfg)
    losses = [h["train_loss"] for h in run.history]
    assert losses[-1] < 0.9 * losses[0]
    again, _ = train(featured, cfg)
    assert [h["train_loss"] for h in again.history] == pytest.approx(losses, rel=1e-5)


def test_an_ensemble_mixes_its_members_and_survives_saving(featured, tmp_path):
    """members=2: each member is the single network its seed trains; every decision is the mean of their
    probabilities (checked against the members' own softmax); the run saves, loads and decodes the same."""
    from choreo.baselines.cau.choreonet import ModelConfig, position_features

    cfg = TrainConfig(model="choreonet", epochs=4, patience=100, n_test=0, seed=3)
    ens, _ = train(featured, cfg, model_config=ModelConfig(members=2))
    single = {s: train(featured, TrainConfig(**{**cfg.__dict__, "seed": s}))[0] for s in (3, 4)}
    for k, s in enumerate((3, 4)):
        got, want = ens.model.members[k].state_dict(), single[s].model.state_dict()
        assert all(torch.equal(got[n], want[n]) for n in want), f"member {k} is not the run of seed {s}"
    assert {h["member"] for h in ens.history} == {0, 1} and ens.epochs == 4  # epochs per network, not summed

    _, music, _ = load_corpus(featured, ens.vocab)
    m = music["demo-waltz"]
    x = torch.from_numpy(m.features)[None]
    with torch.no_grad():
        enc = ens.model.encoder(x)  # (1, 2 * music_dim, L)
        assert enc.shape[1] == 2 * ens.model_config.music_dim
        times = torch.tensor([[1.0], [2.5]])
        prev = torch.tensor([[1, 1, 1], [2, 1, 1]])
        pos = torch.from_numpy(position_features(np.array([0, 1]), np.array([0, 3]), None, True))  # (2, N_POS)
        mix, _ = ens.model.step(
            ens.model.music(enc.expand(2, -1, -1), times, torch.ones(2, dtype=torch.bool))[:, 0], prev, pos, None
        )
        probs = []
        for s in (3, 4):
            net = single[s].model
            e = net.encoder(x).expand(2, -1, -1)
            logits, _ = net.step(net.music(e, times, torch.ones(2, dtype=torch.bool))[:, 0], prev, pos, None)
            probs.append(torch.softmax(logits, -1))
    assert torch.allclose(mix.exp(), (probs[0] + probs[1]) / 2, atol=1e-6)
    assert not torch.allclose(probs[0], probs[1], atol=1e-3)  # two seeds, two different networks

    save_run(ens, tmp_path / "ens")
    back = load_run(tmp_path / "ens")
    assert back.model_config.members == 2
    for bounds in (Bounds(), Bounds(start_beat=0, n_steps=10)):
        a = generate(ens.model, ens.vocab, m, "W", bounds=bounds, **ens.decoding())
        b = generate(back.model, back.vocab, m, "W", bounds=bounds, **back.decoding())
        assert a.tokens and (a.tokens, a.start_beat) == (b.tokens, b.start_beat)


def test_the_length_prior_is_a_density_over_beats_around_the_types_dances():
    from choreo.baselines.cau.choreonet import length_log_prior
    from choreo.dataset.records import DANCE_TYPES

    n = 640
    prior = length_log_prior({"W": [72, 84, 84, 96], "T": [352, 544]}, n)  # (types, n)
    assert prior.shape == (len(DANCE_TYPES), n)
    p = np.exp(prior.astype(np.float64))
    assert np.allclose(p.sum(axis=1), 1.0, atol=1e-5) and (p[:, 0] == 0).all()
    w, t, c = (list(DANCE_TYPES).index(k) for k in "WTC")
    assert int(np.argmax(prior[w])) == 84  # the mode: two of the four dances last 84 beats
    assert p[w, 50:130].sum() > 0.9  # a Waltz of 50-130 beats; 300 beats is possible but unlikely
    assert 0 < p[w, 600] < p[w, 300] < p[w, 150]  # possible, and the farther from the Waltzes the less likely
    assert p[t, 250:640].sum() > 0.9 and int(np.argmax(prior[t])) in range(330, 560)
    assert p[t, 5] < p[t, 100] < p[t, 200]  # music too short for any Tango: the longest dance it holds is likeliest
    assert np.allclose(p[c, 1:], 1.0 / (n - 1))  # no Cha-cha among the dances: every length alike


def test_an_untrained_end_head_ends_a_dance_where_the_type_s_dances_end():
    """The prior sets the end before any training: the Tango of a fresh network lasts about as long as the
    training Tangos, not the few dozen beats its untrained head would score highest."""
    from choreo.baselines.cau.choreonet import ModelConfig, build

    torch.manual_seed(0)
    net = build(ModelConfig(vocab_size=12)).eval()
    net.set_end_prior({"T": [400, 420, 440]})
    E = net.cfg.end_beats
    grid_s = np.arange(E) * 0.5
    with torch.no_grad():
        enc = net.encoder(torch.zeros(1, N_CHANNELS, int(E * 0.5 * FEATURE_FPS)))
        logits = net.end_logits(
            enc,
            torch.from_numpy(grid_s.astype(np.float32))[None],
            torch.zeros(1, E, 4),
            torch.arange(E)[None],
            torch.tensor([2]),  # Tango
            torch.arange(E)[None] > 0,
            torch.tensor([float(grid_s[-1])]),
        )
    assert 380 <= int(torch.argmax(logits[0])) <= 460


def test_beats_in_music_go_on_after_the_tracker_lost_the_beat():
    from choreo.baselines.cau.data import TrackMusic

    grid = np.arange(21) * 0.5  # detected beats 0..10 s, 120 bpm
    m = TrackMusic("t", grid, np.ones(21, int), 4, np.zeros((N_CHANNELS, 20 * FEATURE_FPS), np.float32))  # 20 s
    assert m.beats_in_music() == 21 + 20  # 10.5 .. 20.0 s at the median period: the last one starts at 20.0 s
    assert m.beat_time(40) == pytest.approx(20.0)


def test_a_free_dance_ends_where_the_music_goes_on_after_the_detected_grid(featured, tmp_path):
    """Cut a track's detected grid to its first 8 beats: in free mode the dance still lasts about as long as the
    training dances (the length prior), on beats extrapolated at the grid's period, not 8 beats; the end head
    reads where the music stops."""
    from dataclasses import replace

    run, _ = train(featured, TrainConfig(model="choreonet", epochs=2, patience=100, n_test=0, seed=0))
    assert run.model_config.end_length_prior and run.model_config.end_sees_track_end
    dances, music, _ = load_corpus(featured, run.vocab)
    d = next(x for x in dances if x.track_id == "demo-waltz")
    m = music["demo-waltz"]
    cut = replace(m, grid_s=m.grid_s[:8], beat_in_bar=m.beat_in_bar[:8])
    assert cut.beats_in_music() > d.total_beats > 8
    g = generate(run.model, run.vocab, cut, "W", bounds=Bounds(start_beat=0), method="greedy", **run.decoding())
    assert g.total_beats > 8 and g.total_beats >= 0.5 * d.total_beats, (g.total_beats, d.total_beats)
    assert cut.beat_time(g.start_beats[-1]) < cut.duration_s
    # the head reads the music left after each candidate end
    E = 6
    args = (
        torch.from_numpy(m.grid_s[:E].astype(np.float32))[None],
        torch.zeros(1, E, 4),
        torch.arange(E)[None],
        torch.tensor([3]),
        torch.ones(1, E, dtype=torch.bool),
    )
    with torch.no_grad():
        enc = run.model.encoder(torch.from_numpy(m.features)[None])
        here = run.model.end_logits(enc, *args, torch.tensor([m.duration_s]))
        longer = run.model.end_logits(enc, *args, torch.tensor([m.duration_s + 120.0]))
    assert not torch.allclose(here, longer)


def test_a_run_saved_before_the_length_prior_loads_as_it_was_trained(featured, tmp_path):
    from choreo.baselines.cau.choreonet import ModelConfig

    cfg = TrainConfig(model="choreonet", epochs=2, patience=100, n_test=0, seed=0)
    old, _ = train(featured, cfg, model_config=ModelConfig(end_sees_track_end=False, end_length_prior=False))
    save_run(old, tmp_path / "old")
    meta = json.loads((tmp_path / "old" / "run.json").read_text())
    del meta["model_config"]["end_sees_track_end"], meta["model_config"]["end_length_prior"]
    (tmp_path / "old" / "run.json").write_text(json.dumps(meta))
    back = load_run(tmp_path / "old")
    assert not back.model_config.end_sees_track_end and not back.model_config.end_length_prior
    _, music, _ = load_corpus(featured, old.vocab)
    m = music["demo-waltz"]
    want = generate(old.model, old.vocab, m, "W", **old.decoding())
    got = generate(back.model, back.vocab, m, "W", **back.decoding())
    assert (got.tokens, got.start_beat, got.n_beats) == (want.tokens, want.start_beat, want.n_beats)


def test_a_run_replaces_the_run_in_its_folder_whole_and_refuses_other_folders(featured, tmp_path, capsys):
    """An n-gram trained into a ChoreoNet run's folder leaves no network weights beside its run.json; a folder of
    other files, or a file, is refused before training, with nothing written."""
    out = tmp_path / "run"
    net, _ = train(featured, TrainConfig(model="choreonet", epochs=1, n_test=0, seed=0))
    save_run(net, out)
    assert (out / "weights.safetensors").is_file()
    assert main(["train", "cau", str(featured.root), "--model", "ngram", "-o", str(out), "--heldout", "0"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["history.json", "loss.html", "run.json"]
    assert "(history.json, loss.html, run.json)" in capsys.readouterr().out
    assert load_run(out).train_config.model == "ngram"
    import os
    import stat

    from choreo.dataset.store import current_umask

    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~current_umask()  # as mkdir makes it: colleagues read it
    elsewhere = tmp_path / "disk" / "run"
    elsewhere.mkdir(parents=True)
    os.symlink(elsewhere, tmp_path / "link")  # a run folder that is a link to another disk
    save_run(net, tmp_path / "link")
    assert (tmp_path / "link").is_symlink() and (elsewhere / "weights.safetensors").is_file()
    assert [p.name for p in (tmp_path / "disk").iterdir()] == ["run"]  # nothing left beside it
    (tmp_path / "link").unlink()
    shutil.rmtree(tmp_path / "disk")
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "mine.txt").write_text("x")
    (tmp_path / "afile").write_text("x")
    for dest, says in [("notes", "holds files that are not a run's (mine.txt)"), ("afile", "is a file")]:
        assert main(["train", "cau", str(featured.root), "--model", "ngram", "-o", str(tmp_path / dest)]) == 2
        assert says in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "notes", "run"]  # no temporary folder left
    assert [p.name for p in (tmp_path / "notes").iterdir()] == ["mine.txt"]


def test_a_tiny_run_makes_a_dance_on_the_demo(featured):
    """Trained on the two demo dances, ChoreoNet writes a dance of CAUs, not a run of waits."""
    run, _ = train(featured, TrainConfig(model="choreonet", epochs=60, patience=100, n_test=0, seed=0))
    dances, music, _ = load_corpus(featured, run.vocab)
    for d in dances:
        g = generate(run.model, run.vocab, music[d.track_id], d.dance_type)
        assert g.tokens and all(t != NIL for t in g.tokens), g
        assert abs(g.start_beat - d.start_beat) <= 2
        assert sum(t == c for t, c in zip(g.tokens, d.caus)) >= len(d.caus) // 2  # it learnt the demo's sequence


def test_generation_obeys_beats_dance_type_and_bounds(featured, tmp_path):
    run, _ = train(featured, TrainConfig(model="choreonet", epochs=5, n_test=0, seed=0))
    save_run(run, tmp_path / "run")
    run = load_run(tmp_path / "run")
    assert {"run.json", "weights.safetensors", "history.json", "loss.html"} <= {
        p.name for p in (tmp_path / "run").iterdir()
    }
    assert not list((tmp_path / "run").glob("*.pt"))  # no pickle is written
    _, music, _ = load_corpus(featured, run.vocab)
    m = music["demo-waltz"]
    for method in ("greedy", "sample", "beam", "mbr"):
        g = generate(run.model, run.vocab, m, "W", method=method, seed=1, beam=3, mbr_samples=4)
        assert all(run.vocab.dance_type[t] in (None, "W") for t in g.tokens)
        assert all(b2 == b1 + n for b1, n, b2 in zip(g.start_beats, g.n_beats, g.start_beats[1:]))
        assert not g.tokens or (g.start_beats[0] == g.start_beat and g.start_beats[-1] < len(m.grid_s))
        assert all(n == run.vocab.beats[t] for t, n in zip(g.tokens, g.n_beats))
        # a span: the dance starts on its first beat and never runs past its end
        s = generate(
            run.model,
            run.vocab,
            m,
            "W",
            method=method,
            bounds=Bounds(start_beat=4, end_beat=40),
            seed=1,
            beam=3,
            mbr_samples=4,
        )
        assert (
            s.start_beat == 4
            and s.start_beats[0] == 4
            and 4 + s.total_beats <= 40
            and s.ended_by in ("span full", "EOD")
        )
        assert 40 - (4 + s.total_beats) < max(
            run.vocab.beats[t] for t in run.vocab.tokens if run.vocab.dance_type[t] == "W"
        )
        # a number of steps: exactly that many, also past the grid's end
        n = generate(
            run.model,
            run.vocab,
            m,
            "W",
            method=method,
            bounds=Bounds(start_beat=0, n_steps=25),
            seed=1,
            beam=3,
            mbr_samples=4,
        )
        assert len(n.tokens) == 25 and n.ended_by == "steps"
    a = generate(run.model, run.vocab, m, "W", method="sample", seed=5, temperature=1.5).tokens
    assert a == generate(run.model, run.vocab, m, "W", method="sample", seed=5, temperature=1.5).tokens
    with pytest.raises(ValueError, match="not after its start"):
        generate(run.model, run.vocab, m, "W", bounds=Bounds(start_beat=9, end_beat=9))


def _dance(steps: str) -> Generated:
    toks = steps.split()
    return Generated(toks, list(range(len(toks))), [1] * len(toks), 0, "steps")


def test_mbr_keeps_the_dance_most_like_the_others():
    """Hand-made candidates: the greedy dance first, then the 'samples'."""
    greedy, a, b, far = _dance("x y z w v"), _dance("a b c d e"), _dance("a b c d f"), _dance("q r s t u")
    # 'a b c d e' was drawn twice and shares four of its five steps in order with 'a b c d f': it wins over the
    # greedy dance, which agrees with nothing
    assert mbr_choice([greedy, a, b, _dance("a b c d e"), far]).tokens == a.tokens
    # one draw each, nothing shared: every candidate has the same expected gain, and the greedy one is kept
    assert mbr_choice([greedy, far, _dance("k l m n o")]) is greedy
    # the same dance every time: that dance
    assert mbr_choice([a, _dance("a b c d e")]).tokens == a.tokens


def test_mbr_scores_pairs_as_sacrebleu_sentence_bleu_does():
    """mbr_choice counts n-grams once per candidate; its pair scores must be sacrebleu's sentence BLEU-4 with
    effective order (the expected gains are compared on random dances over a small alphabet, so pairs share
    n-grams of every order, and on dances shorter than 4 steps)."""
    import random

    from choreo.baselines.cau import generate as gen

    rng = random.Random(7)
    cands = [_dance(" ".join(rng.choice("abcd") for _ in range(rng.randint(1, 12)))) for _ in range(25)]
    text = [" ".join(c.tokens) for c in cands]
    drawn = Counter(text)
    bleu = BLEU(tokenize="none", effective_order=True)
    gain = {
        h: sum(n * bleu.sentence_score(h, [r]).score for r, n in drawn.items() if r != h) + (drawn[h] - 1) * 100.0
        for h in drawn
    }
    best = max(drawn, key=lambda h: (gain[h], -text.index(h)))
    assert " ".join(mbr_choice(cands).tokens) == best
    assert gen.MBR_BLEU.effective_order and gen.MBR_BLEU.max_ngram_order == 4
    assert gen.mbr_signature() == "nrefs:1|case:mixed|eff:yes|tok:none|smooth:exp|version:2.6.0"
    # every candidate but one moved away in turn: the choice still follows sacrebleu's gains
    for drop in range(0, 25, 5):
        rest = cands[:drop] + cands[drop + 1 :]
        t = [" ".join(c.tokens) for c in rest]
        d = Counter(t)
        g = {
            h: sum(n * bleu.sentence_score(h, [r]).score for r, n in d.items() if r != h) + (d[h] - 1) * 100.0
            for h in d
        }
        assert " ".join(mbr_choice(rest).tokens) == max(d, key=lambda h: (g[h], -t.index(h)))


def test_sampled_candidates_decoded_together_equal_each_decoded_alone(featured, tmp_path):
    """MBR decodes its sampled dances in one batch; each must be the dance that sampling with its seed alone
    makes (same steps, start and ending), in every bound."""
    from choreo.baselines.cau import generate as gen

    run, _ = train(featured, TrainConfig(model="choreonet", epochs=3, n_test=0, seed=0))
    _, music, _ = load_corpus(featured, run.vocab)
    m = music["demo-waltz"]
    for bounds in (Bounds(), Bounds(start_beat=2, end_beat=60), Bounds(start_beat=0, n_steps=12)):
        alone = [
            generate(run.model, run.vocab, m, "W", method="sample", bounds=bounds, seed=s, **run.decoding())
            for s in range(6)
        ]
        kw = run.decoding()
        enc = run.model.encoder(torch.from_numpy(m.features)[None])
        memo: dict = {}
        ctxs = [
            gen._Context(run.model, run.vocab, m, "W", bounds, 0, kw.get("lm"), kw.get("lm_weight", 0.0), enc, memo)
            for _ in range(6)
        ]
        with torch.no_grad():
            together = gen._decode(ctxs, "sample", 1.0, list(range(6)), 2000)
        assert len({tuple(g.tokens) for g in alone}) > 1  # the seeds make different dances
        for a, t in zip(alone, together):
            assert (a.tokens, a.start_beat, a.n_beats, a.ended_by) == (t.tokens, t.start_beat, t.n_beats, t.ended_by)


def test_mbr_and_no_repeat_from_the_command_line(featured, tmp_path, capsys):
    run, _ = train(featured, TrainConfig(model="choreonet", epochs=3, n_test=0, seed=0))
    save_run(run, tmp_path / "r")
    audio = next((featured.root / "audio").iterdir())
    args = ["predict", str(tmp_path / "r"), str(audio), "--dance-type", "W"]
    assert main(args + ["--method", "mbr", "--no-repeat", "2", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "mbr seed 3 temperature 1.0 of 64 samples, no 2-gram repeated" in out
    assert " beats  " in out  # its steps are listed
    # what --no-repeat asks: in 30 steps from the sampled candidates, no pair of consecutive steps comes twice
    _, music, _ = load_corpus(featured, run.vocab)
    for method in ("mbr", "sample", "greedy"):
        g = generate(
            run.model,
            run.vocab,
            music["demo-waltz"],
            "W",
            method=method,
            bounds=Bounds(start_beat=0, n_steps=30),
            no_repeat=2,
            mbr_samples=8,
        )
        assert len(g.tokens) == 30, g.tokens
        # a pair comes twice only where every step the type allows after its first step had come after it already
        # (the decoder then relaxes the rule rather than end the dance early)
        allowed = {t for t, ok in zip(run.vocab.tokens, run.vocab.allowed("W")) if ok and t != EOD}
        seen: set[tuple[str, str]] = set()
        for i, pair in enumerate(zip(g.tokens, g.tokens[1:])):
            if pair in seen:
                assert {(pair[0], t) for t in allowed} <= seen, (method, i, g.tokens)
            seen.add(pair)
    assert main(args + ["--no-repeat", "-1"]) == 2
    assert "expected 0 or more, got -1" in capsys.readouterr().err


def test_the_command_line_offers_every_decoding_method():
    from choreo import cli_models

    assert cli_models.DECODING_METHODS == DECODING_METHODS
    assert cli_models.DEFAULT_METHOD == DEFAULT_METHOD == "mbr"


def test_ngram_distribution_is_nltks_score_of_every_token(featured):
    """The n-gram's vectorised Kneser-Ney table gives nltk's own ``lm.score`` for every token, in contexts seen
    in training, shorter ones, unseen ones and ones with unknown tokens."""
    import random

    v = build_vocabulary(featured)
    dances, _, _ = load_corpus(featured, v)
    model = NgramModel(NgramConfig(), v.tokens).fit(dances)
    rng = random.Random(3)
    checked = 0
    for dt, lm in model.lms.items():
        words = sorted(set(lm.vocab))
        seqs = model.sequences[dt]
        for trial in range(60):
            if trial % 2:
                seq = rng.choice(seqs)
                ctx = (["<s>"] * 3 + seq[: rng.randrange(len(seq))])[-rng.randint(0, 3) :]
            else:
                ctx = [rng.choice(words + ["never-seen"]) for _ in range(rng.randint(0, 3))]
            p = model.tables[dt].distribution(tuple(ctx))
            for w in words:
                assert p[model.tables[dt].col[w]] == pytest.approx(lm.score(w, list(ctx)), abs=1e-12), (dt, ctx, w)
                checked += 1
    assert checked > 1000


def test_ngram_is_music_blind_and_backs_off(featured):
    v = build_vocabulary(featured)
    dances, music, _ = load_corpus(featured, v)
    model = NgramModel(NgramConfig(), v.tokens).fit(dances)
    g = generate(model, v, music["demo-chacha"], "C")
    assert g.tokens and all(v.dance_type[t] in (None, "C") for t in g.tokens)
    assert g.start_beat == 4  # the type's most common start in training, whatever the music
    # the same dance on other music: a music-blind model writes the same steps
    assert (
        generate(model, v, music["demo-waltz"], "C", bounds=Bounds(start_beat=0, n_steps=6)).tokens
        == generate(model, v, music["demo-chacha"], "C", bounds=Bounds(start_beat=0, n_steps=6)).tokens
    )
    allowed = v.allowed("C")
    seen = np.exp(model.logp("C", ["C-0-1", "C-1-1", "C-2-1"], allowed))
    assert seen.sum() == pytest.approx(1.0) and v.tokens[int(np.argmax(seen))] == "C-3-1"
    # a context never seen backs off to shorter ones: in training C-3-1 is always followed by C-1-1
    unseen = np.exp(model.logp("C", ["C-0-1", "C-0-1", "C-3-1"], allowed))
    assert unseen.sum() == pytest.approx(1.0) and v.tokens[int(np.argmax(unseen))] == "C-1-1"
    assert not np.exp(model.logp("C", [], allowed))[~allowed].any()


@pytest.mark.parametrize(
    "hyp, ref",
    [
        (["W-1-1", "W-2-1", "W-3-1", "W-4-1"], ["W-1-1", "W-2-1", "W-3-1", "W-4-1"]),
        (["W-1-1", "W-2-1", "NIL", "W-4-1", "W-1-1"], ["W-1-1", "W-2-1", "W-3-1", "W-4-1", "W-1-1"]),
        (["C-1-3", "C-18-1"], ["C-1-3", "C-18-1", "C-1-3"]),
    ],
)
def test_bleu_keeps_cau_names_whole(hyp, ref):
    scores, sig = bleu_scores([hyp], [ref])
    assert "tok:none" in sig and "smooth:exp" in sig
    if hyp == ref:
        assert scores == {n: pytest.approx(1.0) for n in range(1, 5)}
    # 'C-1-3' must count as one token: a default-tokenized BLEU would split it and score differently
    assert BLEU(tokenize="none").corpus_score([" ".join(hyp)], [[" ".join(ref)]]).sys_len == len(hyp)


def test_bleu_golden_figures_by_hand():
    """Two cases worked out on paper (sacrebleu's 'exp' smoothing: the k-th zero precision counts 1 / 2^k matches)."""
    # 1) a prefix of the reference: every precision is 1, brevity penalty exp(1 - 5/4)
    s, _ = bleu_scores([["a", "b", "c", "d"]], [["a", "b", "c", "d", "e"]])
    assert s[4] == pytest.approx(math.exp(-0.25), abs=1e-9) and s[1] == pytest.approx(math.exp(-0.25), abs=1e-9)
    # 2) 'a b a b' against 'a b c d': p1 = 2/4 (clipped), p2 = 1/3, p3 = 0/2 -> (1/2)/2, p4 = 0/1 -> (1/4)/1; equal
    # lengths
    s, _ = bleu_scores([["a", "b", "a", "b"]], [["a", "b", "c", "d"]])
    assert s[2] == pytest.approx(math.sqrt(0.5 * 1 / 3), abs=1e-9)
    assert s[4] == pytest.approx((0.5 * (1 / 3) * 0.25 * 0.25) ** 0.25, abs=1e-9)  # 0.3195
    # steps only: the waits go on both sides before counting
    o = DanceOutcome("W", [NIL, NIL, "a", "b", "c", "d"], [NIL, "a", "b", "c", "d", "e"], 2, 1, 4, 5, [None] * 4)
    met, _ = dance_metrics([o])
    assert met.bleu_steps[4] == pytest.approx(math.exp(-0.25), abs=1e-9)
    assert met.bleu_waits[4] < met.bleu_steps[4]  # NIL NIL against NIL: one wait unmatched


def test_choreographer_metrics_on_known_cases():
    assert start_error_beats([0, 4, 10], [0, 2, 3]) == 2  # errors 0, 2, 7 -> median 2
    assert length_ratio([30, 60, 120], [60, 60, 60]) == 1.0  # ratios 0.5, 1, 2 -> median 1
    assert length_ratio([45], [60]) == 0.75
    assert nonempty_share([[NIL, NIL], [NIL, "W-1-1"], [], ["W-2-1"]]) == 0.5
    assert type_share(["W", "C"], [["W", "W", None, "C"], ["C"]]) == 0.8  # 4 of 5 steps fit their dance
    outs = [
        DanceOutcome("W", [NIL] * 3, ["W-1-1"], 3, 0, 0, 3, []),
        DanceOutcome("C", ["C-1-1"], ["C-1-1"], 0, 0, 4, 4, ["C"]),
    ]
    met, _ = dance_metrics(outs)
    assert met.nonempty_share == 0.5 and met.type_share == 1.0 and met.start_error_beats == 1.5 and met.n_dances == 2


def test_seen_ngram_ceiling_on_a_case_worked_by_hand():
    """Training holds 'a b c' and 'c d'; the held-out dance is 'a b c d a'.

    1-grams a b c d a: all seen (5/5). 2-grams ab bc cd da: ab, bc, cd seen (3/4).
    3-grams abc bcd cda: abc seen (1/3). 4-grams abcd bcda: none (0/2) -> ceiling 0.
    """
    share, ceiling = seen_ngram_ceiling([["a", "b", "c", "d", "a"]], [["a", "b", "c"], ["c", "d"]])
    assert share == {1: 1.0, 2: 0.75, 3: pytest.approx(1 / 3), 4: 0.0} and ceiling == 0.0
    share, ceiling = seen_ngram_ceiling([["a", "b", "c", "d", "a"]], [["a", "b", "c"], ["c", "d"]], max_order=3)
    assert ceiling == pytest.approx((1.0 * 0.75 * (1 / 3)) ** (1 / 3))  # 0.630
    # corpus-level: counts add up over the references ('x y' adds an unseen 1-gram x and seen y, unseen 2-gram x y)
    share, _ = seen_ngram_ceiling([["a", "b"], ["x", "b"]], [["a", "b"]], max_order=2)
    assert share == {1: 0.75, 2: 0.5}
    # a dance the model was trained on is reachable whole: the ceiling is 1
    assert seen_ngram_ceiling([["a", "b", "c", "d"]], [["a", "b", "c", "d"]])[1] == pytest.approx(1.0)


def test_bleu_rejects_unpaired_input():
    with pytest.raises(ValueError, match="must pair up"):
        bleu_scores([["a"]], [])


def test_commands_train_evaluate_predict(featured, tmp_path, capsys):
    ds = str(featured.root)
    assert (
        main(["train", "cau", ds, "--model", "choreonet", "-o", str(tmp_path / "r"), "--epochs", "3", "--heldout", "1"])
        == 0
    )
    assert main(["train", "cau", ds, "--model", "ngram", "-o", str(tmp_path / "n"), "--heldout", "1"]) == 0
    capsys.readouterr()
    for mode in ("free", "span", "steps"):
        assert main(["evaluate", "cau", str(tmp_path / "r"), str(tmp_path / "n"), ds, "--mode", mode]) == 0
        out = capsys.readouterr().out
        assert (
            "| choreonet | 1 | 1 |" in out and "| ngram | 1 | 1 |" in out and "tok:none" in out and "steps only" in out
        )
    assert main(["evaluate", "cau", str(tmp_path / "r"), str(tmp_path / "n"), ds, "--format", "json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert "tok:none" in data["signature"] and {r["model"] for r in data["rows"]} == {"choreonet", "ngram"}
    assert all(set(r["bleu_steps"]) == {"1", "2", "3", "4"} and "length_ratio" in r["other"] for r in data["rows"])
    audio = next((featured.root / "audio").iterdir())
    assert main(["predict", str(tmp_path / "r"), str(audio), "--dance-type", "T"]) == 2
    assert "trained on dance types" in capsys.readouterr().err
    # a span the user chooses: the dance starts on the beat nearest 3 s and fills the music up to 20 s
    assert (
        main(["predict", str(tmp_path / "r"), str(audio), "--dance-type", "W", "--start-s", "3", "--end-s", "20"]) == 0
    )
    out = capsys.readouterr().out
    assert "span 3.00-20.00 s" in out and "starts on grid beat" in out
    assert (
        main(["predict", str(tmp_path / "r"), str(audio), "--dance-type", "W", "--start-s", "20", "--end-s", "3"]) == 2
    )
    assert "not after its start" in capsys.readouterr().err
    assert main(["predict", str(tmp_path / "r"), str(audio), "--dance-type", "W", "--start-s", "900"]) == 2
    assert "outside the music's beats" in capsys.readouterr().err


def test_an_ensemble_from_the_command_line(featured, tmp_path, capsys):
    ds = str(featured.root)
    out = tmp_path / "ens"
    args = ["train", "cau", ds, "--model", "choreonet", "--epochs", "2", "--heldout", "0", "-o"]
    assert main(args + [str(out), "--members", "2"]) == 0
    said = capsys.readouterr().out
    assert "ensemble of 2 networks; member 0 (seed offset 0): best validation loss" in said and "member 1" in said
    assert load_run(out).model_config.members == 2
    audio = next((featured.root / "audio").iterdir())
    assert main(["predict", str(out), str(audio), "--dance-type", "W", "--method", "greedy"]) == 0
    assert "starts on grid beat" in capsys.readouterr().out
    for bad, why in ((["--members", "0"], "at least 1"), (["--members", "2", "--model", "ngram"], "neural models")):
        assert main(args + [str(tmp_path / "bad")] + bad) == 2
        assert why in capsys.readouterr().err
        assert not (tmp_path / "bad").exists()


def test_predict_into_writes_a_draft(featured, tmp_path, capsys):
    import soundfile as sf

    from choreo.dataset.choreography import latest
    from choreo.dataset.demo import click_track
    from choreo.dataset.store import Dataset

    dst = tmp_path / "ds"
    shutil.copytree(featured.root, dst)
    run, _ = train(featured, TrainConfig(model="choreonet", epochs=3, n_test=0))
    save_run(run, tmp_path / "r")
    x, _ = click_track(duration_s=20.0, bpm=90.0, beats_per_bar=3)
    sf.write(tmp_path / "song.wav", x, 22050)
    assert (
        main(
            [
                "predict",
                str(tmp_path / "r"),
                str(tmp_path / "song.wav"),
                "--dance-type",
                "W",
                "--into",
                str(dst),
                "--method",
                "sample",
                "--seed",
                "3",
                "--start-s",
                "2",
                "--end-s",
                "15",
            ]
        )
        == 0
    )
    ch = latest(Dataset.open(dst).read("choreographies"))
    draft = ch[ch["annotator"] == "model:choreonet"]
    assert len(draft) == 1 and draft.iloc[0]["status"] == "draft"
    comment = draft.iloc[0]["comment"]
    # the draft says which run made it and how: a reviewer can reproduce it
    assert str(tmp_path / "r") in comment and "sample seed 3" in comment and "span 2.00-15.00 s" in comment
    assert abs(float(draft.iloc[0]["start_s"]) - 2.0) < 0.4 and float(draft.iloc[0]["end_s"]) <= 15.4


def test_bad_inputs(featured, tmp_path):
    from choreo.dataset.store import Dataset

    empty = Dataset.create(tmp_path / "empty")
    with pytest.raises(DatasetError, match="no dance \\(approved by a person\\) with steps to learn from"):
        train(empty, TrainConfig(epochs=1))
    (tmp_path / "bad").mkdir()
    with pytest.raises(DatasetError, match="no run.json"):
        load_run(tmp_path / "bad")
    (tmp_path / "bad" / "run.json").write_text("{not json")
    with pytest.raises(DatasetError, match="not a readable run file"):
        load_run(tmp_path / "bad")
    (tmp_path / "bad" / "run.json").write_text('{"format": 1}')
    with pytest.raises(DatasetError, match="not a run of this toolkit"):
        load_run(tmp_path / "bad")
    assert main(["predict", str(tmp_path / "nothing"), "x.wav", "--dance-type", "W"]) == 2


def test_real_release_few_epochs(release_grids, tmp_path):
    """A few epochs of ChoreoNet on real dances (the release with the features of 12 of its tracks)."""
    from choreo.dataset.store import Dataset

    ds = Dataset.open(shutil.copytree(release_grids.root, tmp_path / "ds"))
    run, test = train(ds, TrainConfig(model="choreonet", epochs=4, n_test=1, seed=0))
    assert len(run.history) == 4 and run.history[-1]["train_loss"] < run.history[0]["train_loss"]
    assert run.split.dance_types and len(test) == 1
    # the dances whose music is absent, or has no features here, train the decoder too
    dances, _, _ = load_corpus(ds, run.vocab)
    assert len(dances) == 57 and sum(d.has_music for d in dances) == 12


def test_evaluate_release_format_predictions(featured, tmp_path, capsys):
    """The dataset's own dances, exported in the release format, score BLEU 1 against themselves."""
    from choreo.dataset.recipes.choreonet import export_release

    export_release(featured, tmp_path / "pred", copy_media=False)
    assert main(["evaluate", "cau", "--predictions", str(tmp_path / "pred" / "choreography"), str(featured.root)]) == 0
    out = capsys.readouterr().out
    assert "| 1.000 / 1.000 / 1.000 / 1.000 | 1.000 / 1.000 / 1.000 / 1.000 |" in out and "| 1 | 2 |" in out
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "x.json").write_text("[{")
    assert main(["evaluate", "cau", "--predictions", str(tmp_path / "bad"), str(featured.root)]) == 2


class _Payload:
    """A pickle that runs a shell command when it is loaded."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_shared_model_file_cannot_run_code(featured, tmp_path, capsys):
    """A run directory with a malicious pickle: neither loading, predicting nor evaluating executes it."""
    import pickle

    marker = tmp_path / "pwned"
    evil = tmp_path / "evil"
    evil.mkdir()
    (evil / "model.pt").write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(DatasetError, match="pickle checkpoints are not loaded"):
        load_run(evil)
    audio = next((featured.root / "audio").iterdir())
    assert main(["predict", str(evil), str(audio), "--dance-type", "W"]) == 2
    assert main(["evaluate", "cau", str(evil), str(featured.root)]) == 2
    assert "pickle checkpoints are not loaded" in capsys.readouterr().err
    # beside a real run, the pickle is ignored: only run.json and weights.safetensors are read
    run, _ = train(featured, TrainConfig(model="choreonet", epochs=1, n_test=0))
    save_run(run, tmp_path / "good")
    assert run.lm is not None and load_run(tmp_path / "good").lm is not None  # the fused n-gram travels as JSON too
    (tmp_path / "good" / "model.pt").write_bytes(pickle.dumps(_Payload(marker)))
    load_run(tmp_path / "good")
    assert main(["predict", str(tmp_path / "good"), str(audio), "--dance-type", "W"]) == 0
    assert not marker.exists()
    # the pickle really is live: unpickling it (what torch.load(weights_only=False) did) runs the command
    pickle.loads((evil / "model.pt").read_bytes())
    assert marker.exists()


def test_a_bounded_dance_ends_on_a_figure_dances_end_on(featured):
    """Counted steps end by count, not EOD: the last step also scores the grammar's end after it."""
    v = build_vocabulary(featured)
    _, music, _ = load_corpus(featured, v)
    x, y, z = [t for t, ok in zip(v.tokens, v.allowed("C")) if ok and v.dance_type[t] == "C"][:3]
    seqs = [[x, y, x, y, z], [x, y, x, y, x, y, z], [x, y, x, y, x, y, x, y, z]]
    model = NgramModel(NgramConfig(), v.tokens).fit(
        [
            Dance(
                name=f"d{i}",
                choreography_id=f"d{i}",
                revision=1,
                track_id="t",
                dance_type="C",
                caus=s,
                n_beats=[1] * len(s),
                start_beat=None,
                start_s=0.0,
            )
            for i, s in enumerate(seqs)
        ]
    )
    allowed = v.allowed("C").copy()
    allowed[v.index[EOD]] = False
    # without the end in view the grammar goes on with x after "x y": every dance does that more often than it closes
    assert v.tokens[int(np.argmax(model.logp("C", [x, y], allowed)))] == x
    g = generate(model, v, music["demo-chacha"], "C", bounds=Bounds(start_beat=0, n_steps=3))
    assert g.tokens == [x, y, z] and g.ended_by == "steps"
    # mid-dance nothing changes: five steps still repeat the chain before closing
    assert generate(model, v, music["demo-chacha"], "C", bounds=Bounds(start_beat=0, n_steps=5)).tokens == [
        x,
        y,
        x,
        y,
        z,
    ]
