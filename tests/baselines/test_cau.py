"""CAU prediction: vocabulary and data, a tiny CPU training run, generation rules, BLEU, commands."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
from sacrebleu.metrics import BLEU

from baselines.cau.data import EOD, NIL, build_vocabulary, dance_examples, split_tracks
from baselines.cau.evaluate import bleu_scores
from baselines.cau.generate import generate
from baselines.cau.ngram import NgramConfig, NgramModel
from baselines.cau.train import TrainConfig, load_run, save_run, train
from choreo.cli import main
from dataset.music.pipeline import run_features
from dataset.store import DatasetError


@pytest.fixture(scope="module")
def featured(tmp_path_factory):
    """The demo dataset with its features computed once."""
    from dataset.demo import build_demo
    from dataset.store import Dataset

    root = tmp_path_factory.mktemp("cau") / "ds"
    ds = build_demo(root)
    run_features(ds, workers=1)
    return Dataset.open(root)


def test_vocabulary_and_examples(featured):
    v = build_vocabulary(featured)
    assert v.tokens[:4] == ["<pad>", "SOD", "EOD", "NIL"] and {"W-0-1", "C-3-1"} <= set(v.tokens)
    assert "HOLD" not in v.tokens  # declared but used by no demo dance, so it has no beats to advance by
    assert v.beats["NIL"] == 1 and v.beats["W-0-1"] == 6 and v.beats["C-0-1"] == 8
    ex, music, skipped = dance_examples(featured, v)
    w = next(e for e in ex if e.name == "DEMO_W_1")
    assert w.tokens[:3] == [NIL] * 3 and w.tokens[-1] == EOD  # the dance's own NIL waits, then EOD
    assert w.windows.shape == (len(w.tokens), 14, 1000)
    np.testing.assert_allclose(np.diff(w.time_of_token[:4]), 60 / 90, atol=0.02)  # tokens sit on the detected beats


def test_allowed_tokens_follow_the_dance_type(featured):
    v = build_vocabulary(featured)
    allowed = {t for t, ok in zip(v.tokens, v.allowed("W")) if ok}
    assert "W-1-1" in allowed and "NIL" in allowed and "EOD" in allowed and "C-1-1" not in allowed and "SOD" not in allowed


@pytest.mark.parametrize("n, folds, fold", [(47, None, None), (47, 5, 0), (47, 5, 4), (6, None, None)])
def test_splits_never_share_a_track(n, folds, fold):
    ids = [f"t{i}" for i in range(n)]
    s = split_tracks(ids, seed=3, n_test=2 if n < 10 else 5, n_folds=folds, fold=fold)
    assert not (set(s.train) & set(s.test)) and not (set(s.valid) & set(s.test)) and not (set(s.train) & set(s.valid))
    assert sorted(s.train + s.valid + s.test) == sorted(ids)
    assert split_tracks(ids, seed=3, n_test=2 if n < 10 else 5, n_folds=folds, fold=fold) == s


def test_folds_cover_every_track_once():
    ids = [f"t{i}" for i in range(23)]
    tests = [t for k in range(4) for t in split_tracks(ids, 1, n_folds=4, fold=k).test]
    assert sorted(tests) == sorted(ids)


@pytest.mark.parametrize("model", ["choreonet", "nonrecurrent", "onetoone"])
def test_tiny_training_lowers_the_loss_and_reproduces(featured, model):
    cfg = TrainConfig(model=model, epochs=8, patience=100, n_test=0, seed=7)
    run, _ = train(featured, cfg)
    losses = [h["train_loss"] for h in run.history]
    assert losses[-1] < 0.9 * losses[0]
    again, _ = train(featured, cfg)
    assert [h["train_loss"] for h in again.history] == pytest.approx(losses, rel=1e-5)


def test_generation_obeys_beats_and_dance_type(featured, tmp_path):
    run, _ = train(featured, TrainConfig(model="choreonet", epochs=5, n_test=0, seed=0))
    save_run(run, tmp_path / "run")
    run = load_run(tmp_path / "run")
    assert {"run.json", "weights.safetensors", "history.json", "loss.html"} <= {p.name for p in (tmp_path / "run").iterdir()}
    assert not list((tmp_path / "run").glob("*.pt"))  # no pickle is written
    _, music, _ = dance_examples(featured, run.vocab, with_windows=False)
    m = music["demo-waltz"]
    for method in ("greedy", "sample", "beam"):
        g = generate(run.model, run.vocab, m, "W", method=method, seed=1, beam=3)
        assert all(run.vocab.dance_type[t] in (None, "W") for t in g.tokens)
        assert all(b2 == b1 + n for b1, n, b2 in zip(g.start_beats, g.n_beats, g.start_beats[1:]))
        assert g.start_beats[0] == 0 and g.start_beats[-1] < len(m.grid_s)
        assert all(n == run.vocab.beats[t] for t, n in zip(g.tokens, g.n_beats))
    a = generate(run.model, run.vocab, m, "W", method="sample", seed=5, temperature=1.5).tokens
    assert a == generate(run.model, run.vocab, m, "W", method="sample", seed=5, temperature=1.5).tokens


def test_ngram_generation_is_music_blind(featured):
    v = build_vocabulary(featured)
    ex, music, _ = dance_examples(featured, v, with_windows=False)
    model = NgramModel(NgramConfig(), v.tokens).fit([(e.dance_type, e.tokens) for e in ex])
    g = generate(model, v, music["demo-chacha"], "C")
    assert g.tokens and all(v.dance_type[t] in (None, "C") for t in g.tokens)
    p = model.probs("C", [NIL, NIL, NIL, NIL], v.allowed("C"))
    assert p.sum() == pytest.approx(1.0) and p[v.index["C-0-1"]] > p[v.index["C-3-1"]]


@pytest.mark.parametrize(
    "hyp, ref",
    [
        (["W-1-1", "W-2-1", "W-3-1", "W-4-1"], ["W-1-1", "W-2-1", "W-3-1", "W-4-1"]),
        (["W-1-1", "W-2-1", "NIL", "W-4-1", "W-1-1"], ["W-1-1", "W-2-1", "W-3-1", "W-4-1", "W-1-1"]),
        (["C-1-3", "C-18-1"], ["C-1-3", "C-18-1", "C-1-3"]),
    ],
)
def test_bleu_matches_sacrebleu_and_keeps_cau_names_whole(hyp, ref):
    scores, sig = bleu_scores([hyp], [ref])
    expect = BLEU(tokenize="none", max_ngram_order=4, smooth_method="exp").corpus_score([" ".join(hyp)], [[" ".join(ref)]]).score / 100
    assert scores[4] == pytest.approx(expect) and "tok:none" in sig
    if hyp == ref:
        assert scores == {n: pytest.approx(1.0) for n in range(1, 5)}
    # 'C-1-3' must count as one token: a default-tokenized BLEU would split it and score differently
    assert BLEU(tokenize="none").corpus_score([" ".join(hyp)], [[" ".join(ref)]]).sys_len == len(hyp)


def test_bleu_rejects_unpaired_input():
    with pytest.raises(ValueError, match="must pair up"):
        bleu_scores([["a"]], [])


def test_commands_train_evaluate_predict(featured, tmp_path, capsys):
    ds = str(featured.root)
    assert main(["train", "cau", ds, "--model", "choreonet", "-o", str(tmp_path / "r"), "--epochs", "3", "--heldout", "1"]) == 0
    assert main(["train", "cau", ds, "--model", "ngram", "-o", str(tmp_path / "n"), "--heldout", "1"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "cau", str(tmp_path / "r"), str(tmp_path / "n"), ds]) == 0
    out = capsys.readouterr().out
    assert "| choreonet | 1 | 1 |" in out and "| ngram | 1 | 1 |" in out and "tok:none" in out
    audio = next((featured.root / "audio").iterdir())
    assert main(["predict", str(tmp_path / "r"), str(audio), "--dance-type", "T"]) == 2
    assert "trained on dance types" in capsys.readouterr().err


def test_predict_into_writes_a_draft(featured, tmp_path, capsys):
    from dataset.choreography import latest
    from dataset.demo import click_track
    import soundfile as sf
    from dataset.store import Dataset

    dst = tmp_path / "ds"
    shutil.copytree(featured.root, dst)
    run, _ = train(featured, TrainConfig(model="choreonet", epochs=3, n_test=0))
    save_run(run, tmp_path / "r")
    x, _ = click_track(duration_s=20.0, bpm=90.0, beats_per_bar=3)
    sf.write(tmp_path / "song.wav", x, 22050)
    assert main(["predict", str(tmp_path / "r"), str(tmp_path / "song.wav"), "--dance-type", "W", "--into", str(dst), "--method", "sample", "--seed", "3"]) == 0
    ch = latest(Dataset.open(dst).read("choreographies"))
    draft = ch[ch["annotator"] == "model:choreonet"]
    assert len(draft) == 1 and draft.iloc[0]["status"] == "draft"


def test_bad_inputs(featured, tmp_path):
    from dataset.store import Dataset

    empty = Dataset.create(tmp_path / "empty")
    with pytest.raises(DatasetError, match="no dance has music features"):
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


def test_real_release_few_epochs(release_ds, tmp_path):
    """A few epochs of ChoreoNet on real dances (features of four tracks)."""
    ds_root = tmp_path / "ds"
    shutil.copytree(release_ds.root, ds_root)
    from dataset.store import Dataset

    ds = Dataset.open(ds_root)
    run_features(ds, ["W-15", "W-16", "W-14", "T-5"], workers=2)
    run, test = train(ds, TrainConfig(model="choreonet", epochs=4, n_test=1, seed=0))
    assert len(run.history) == 4 and run.history[-1]["train_loss"] < run.history[0]["train_loss"]
    assert run.split.dance_types and len(test) == 1


def test_evaluate_release_format_predictions(featured, tmp_path, capsys):
    """The dataset's own dances, exported in the release format, score BLEU 1 against themselves."""
    from dataset.recipes.choreonet import export_release

    export_release(featured, tmp_path / "pred", copy_media=False)
    assert main(["evaluate", "cau", "--predictions", str(tmp_path / "pred" / "choreography"), str(featured.root)]) == 0
    out = capsys.readouterr().out
    assert "| 1.000 | 1.000 | 1.000 | 1.000 |" in out and "| 1 | 2 |" in out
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
    (tmp_path / "good" / "model.pt").write_bytes(pickle.dumps(_Payload(marker)))
    load_run(tmp_path / "good")
    assert main(["predict", str(tmp_path / "good"), str(audio), "--dance-type", "W"]) == 0
    assert not marker.exists()
    # the pickle really is live: unpickling it (what torch.load(weights_only=False) did) runs the command
    pickle.loads((evil / "model.pt").read_bytes())
    assert marker.exists()
