"""The evaluation protocol on the real release: k-fold assignment, held-out tracks, the music-blind floor."""

from __future__ import annotations

import json
from collections import Counter

import pytest

from choreo.baselines.cau.protocol import Variant, crossval
from choreo.baselines.cau.report import crossval_table, per_type_table
from choreo.baselines.cau.train import TrainConfig
from choreo.cli import main


@pytest.mark.slow
def test_kfold_protocol_with_the_music_blind_floor(release_grids, tmp_path, capsys):
    """Five stratified folds over the tracks with features (12 of the release's 47 here); every track is held out
    exactly once and never trains then."""
    res = crossval(
        release_grids,
        [Variant("ngram", TrainConfig(model="ngram"))],
        n_folds=5,
        seed=0,
        out=tmp_path / "cv",
        log=lambda m: None,
    )
    saved = json.loads((tmp_path / "cv" / "folds.json").read_text())
    assert saved["n_folds"] == 5 and len(saved["track_fold"]) == 12 and saved["track_fold"] == res.folds
    assert sorted(Counter(res.folds.values()).values()) == [2, 2, 2, 3, 3]
    for k in range(5):
        run = json.loads((tmp_path / "cv" / "ngram" / f"fold{k}" / "run.json").read_text())
        held = {t for t, f in res.folds.items() if f == k}
        assert set(run["split"]["test"]) == held
        assert not held & (set(run["split"]["train"]) | set(run["split"]["valid"]))
        # the floor learns from every dance outside the held-out tracks: validation tracks and the 10 without audio too
        trained = sum(len(v) for v in run["ngram_state"]["sequences"].values())
        assert run["split"]["valid"] and trained == 57 - len(held)
        assert len(run["trained_on"]) == trained and not {d["track_id"] for d in run["trained_on"]} & held
        gen = json.loads((tmp_path / "cv" / "ngram" / f"fold{k}" / "generated.json").read_text())
        assert {g["track"] for g in gen} == held and {g["mode"] for g in gen} == {"free", "span", "steps"}
        # the expert's number of steps, exactly
        assert all(g["ended_by"] == "steps" for g in gen if g["mode"] == "steps")
    for mode in ("free", "span", "steps"):
        rows = [r for r in res.results if r.mode == mode]
        assert len(rows) == 5 and all(
            r.metrics["nonempty_share"] == 1.0 and r.metrics["type_share"] == 1.0 for r in rows
        )
    mean, std = res.summary("ngram", "steps", "bleu4_steps")
    assert 0.15 < mean < 0.5 and std > 0  # the floor is a real one, and folds differ
    assert res.summary("ngram", "span", "length_ratio")[0] == 1.0  # a span is filled exactly
    assert (
        res.per_type["ngram"]["steps"]["T"]["bleu4_steps"] > res.per_type["ngram"]["steps"]["W"]["bleu4_steps"]
    )  # Tango repeats its chains
    table = crossval_table(res, ["ngram"])
    assert table.count("| ngram |") == 3 and " ± " in table
    assert "| ngram | " in per_type_table(res, ["ngram"], "steps")
    assert (
        main(
            [
                "crossval",
                "cau",
                str(release_grids.root),
                "-o",
                str(tmp_path / "cli"),
                "--models",
                "ngram",
                "--folds",
                "3",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert out.count("| ngram |") == 3 and (tmp_path / "cli" / "results.json").exists()
    assert (
        main(
            [
                "crossval",
                "cau",
                str(release_grids.root),
                "-o",
                str(tmp_path / "cli2"),
                "--models",
                "ngram",
                "--folds",
                "3",
                "--format",
                "json",
            ]
        )
        == 0
    )
    data = json.loads(capsys.readouterr().out)
    assert (
        len(data["results"]) == 9
        and {r["bounds"] for r in data["results"]} == {"free", "span", "steps"}
        and "W" in data["per_type"]["ngram"]["steps"]
    )


@pytest.mark.slow
def test_crossval_adds_the_suggestions_of_every_fold(demo, tmp_path, capsys):
    """The demo (two tracks with music, one Waltz and one Cha-cha: one per fold), the n-gram and a one-epoch
    ChoreoNet: every fold's suggestion figures on its held-out dance, in results.json and on stdout."""
    from choreo.dataset.music.pipeline import run_features

    run_features(demo, workers=1)
    args = ["crossval", "cau", str(demo.root), "-o", str(tmp_path / "cv"), "--folds", "2", "--epochs", "1"]
    assert main([*args, "--models", "ngram", "choreonet", "--suggest"]) == 0
    out = capsys.readouterr().out
    assert "ngram suggestions (held-out dances of every fold): hit @1" in out and "choreonet suggestions" in out
    saved = json.loads((tmp_path / "cv" / "results.json").read_text())["suggest"]
    for model in ("ngram", "choreonet"):
        sug = saved[model]
        assert [f["fold"] for f in sug["by_fold"]] == [0, 1] and [f["n_dances"] for f in sug["by_fold"]] == [1, 1]
        assert set(sug["hit_rate"]) == {"1", "3", "5", "9"} and 0 < sug["actions_ratio"] <= 1.5
        assert set(sug["by_type"]) == {"C", "W"} and "traces" not in sug
        # one training track per fold: nothing to choose the weights on, the defaults
        assert [c["fold"] for c in sug["settings"]["weight_choice"]] == [0, 1]
        assert all(c["scores"] == [] for c in sug["settings"]["weight_choice"])
    assert saved["choreonet"]["settings"]["music_read"] is True
    assert saved["ngram"]["shuffled_music"]["actions_ratio"] == saved["ngram"]["actions_ratio"]
    assert main([*args, "--models", "ngram"]) == 0  # without --suggest: no suggestion figures
    assert "suggest" not in json.loads((tmp_path / "cv" / "results.json").read_text())
