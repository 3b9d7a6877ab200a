"""Retraining on new annotations: which dances train, retrain keeps its held-out tracks, the regression gate."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from choreo.baselines.cau.data import training_revisions
from choreo.baselines.cau.retrain import data_change
from choreo.baselines.cau.train import TrainConfig, load_run, save_run, train
from choreo.cli import main
from choreo.dataset.annotation import review, submit
from choreo.dataset.choreography import StepSpec, create_choreography, save_revision
from choreo.dataset.store import Dataset, DatasetError

pytestmark = pytest.mark.slow  # training, clusters, servers or pipelines: minutes in all


@pytest.fixture(scope="module")
def featured(tmp_path_factory):
    from choreo.dataset.demo import build_demo
    from choreo.dataset.music.pipeline import run_features

    root = tmp_path_factory.mktemp("retrain") / "ds"
    run_features(build_demo(root), workers=1)
    return root


@pytest.fixture
def mixed(featured, tmp_path) -> Dataset:
    """The demo's two approved dances beside what must not train by default."""
    shutil.copytree(featured, tmp_path / "ds")
    ds = Dataset.open(tmp_path / "ds")
    w = [StepSpec("W-1-1", 6), StepSpec("W-2-1", 6), StepSpec("W-3-1", 6)]
    save_revision(
        ds, "DEMO_W_1", 1, w, "Ana Ruiz", status="draft", comment="unfinished rework"
    )  # newer draft of an approved dance
    create_choreography(
        ds, "PRED_1", "PRED_1", "demo-waltz", "model:choreonet", w, start_s=1.0, status="draft", comment="predicted"
    )
    create_choreography(ds, "SUB_1", "SUB_1", "demo-waltz", "Bo", w, start_s=2.0, status="draft")
    submit(ds, "SUB_1", 1, w, "Bo")
    create_choreography(
        ds, "BACK_1", "BACK_1", "demo-chacha", "Bo", [StepSpec("C-1-1", 4)] * 3, start_s=2.0, status="draft"
    )
    submit(ds, "BACK_1", 1, [StepSpec("C-1-1", 4)] * 3, "Bo")
    review(ds, "BACK_1", 2, "Ana Ruiz", approve=False, comment="too repetitive")
    return ds


def _chosen(ds: Dataset, include=()) -> dict[str, int]:
    rows = training_revisions(ds.read("choreographies"), include)
    return dict(zip(rows["choreography_id"].astype(str), rows["revision"].astype(int)))


def test_the_default_training_set_is_the_approved_dances_by_people(mixed):
    assert _chosen(mixed) == {"DEMO_W_1": 1, "DEMO_C_1": 1}  # the approved revision, not the newer draft
    assert _chosen(mixed, ("submitted",)) == {"DEMO_W_1": 1, "DEMO_C_1": 1, "SUB_1": 2}
    assert _chosen(mixed, ("drafts",)) == {
        "DEMO_W_1": 2,
        "DEMO_C_1": 1,
        "BACK_1": 3,
    }  # the current drafts; SUB_1 awaits review
    assert _chosen(mixed, ("model",)) == {"DEMO_W_1": 1, "DEMO_C_1": 1}  # the model's dance is only a draft
    assert _chosen(mixed, ("model", "drafts"))["PRED_1"] == 1
    with pytest.raises(DatasetError, match="choose from"):
        _chosen(mixed, ("everything",))
    run, _ = train(mixed, TrainConfig(model="ngram", n_test=0))
    assert sorted((d["choreography_id"], d["revision"], d["status"]) for d in run.trained_on) == [
        ("DEMO_C_1", 1, "approved"),
        ("DEMO_W_1", 1, "approved"),
    ]
    run, _ = train(mixed, TrainConfig(model="ngram", n_test=0, include=("submitted", "drafts", "model")))
    assert {d["choreography_id"] for d in run.trained_on} == {"DEMO_W_1", "DEMO_C_1", "SUB_1", "BACK_1", "PRED_1"}


def test_train_command_warns_and_records_what_it_trained_on(mixed, tmp_path, capsys):
    assert (
        main(
            [
                "train",
                "cau",
                str(mixed.root),
                "--model",
                "ngram",
                "-o",
                str(tmp_path / "r"),
                "--heldout",
                "0",
                "--include",
                "drafts",
                "model",
            ]
        )
        == 0
    )
    cap = capsys.readouterr()
    assert "warning: --include drafts" in cap.err and "warning: --include model" in cap.err
    run = load_run(tmp_path / "r")
    assert (
        run.dataset_revision == mixed.manifest().revision
        and len(run.trained_on) == 4
        and run.train_config.include == ("drafts", "model")
    )


def test_retrain_keeps_the_heldout_tracks_and_reports_the_change(featured, tmp_path, capsys):
    shutil.copytree(featured, tmp_path / "ds")
    ds = Dataset.open(tmp_path / "ds")
    run, _ = train(ds, TrainConfig(model="choreonet", epochs=2, n_test=1, seed=1))
    save_run(run, tmp_path / "old")
    held = list(run.split.test)
    # a reviewer approves a revised dance on the training track
    train_track = next(t for t in ("demo-waltz", "demo-chacha") if t not in held)
    cid = "DEMO_W_1" if train_track == "demo-waltz" else "DEMO_C_1"
    spec = [StepSpec("W-1-1", 6)] * 4 if cid == "DEMO_W_1" else [StepSpec("C-1-1", 4)] * 4
    save_revision(ds, cid, 1, spec, "Ana Ruiz", status="approved", comment="reworked")
    assert main(["retrain", str(tmp_path / "old"), str(ds.root), "-o", str(tmp_path / "new")]) == 0
    out = capsys.readouterr().out
    new = load_run(tmp_path / "new")
    assert new.split.test == held and new.train_config.epochs == 2 and new.model_config == run.model_config
    assert (
        f"{cid} (rev 1 -> 2)" in out
        and "1 revised" in out
        and "| span | bleu4_steps |" in out
        and "bootstrap spread" in out
        and all(f"| suggest | {k} |" in out for k in ("hit_rate_1", "hit_rate_5", "actions_ratio"))
        and "the palette alone" in out
    )
    ch = data_change(run.trained_on, new.trained_on)
    assert ch.revised and not ch.added and not ch.removed
    assert main(["runs", str(ds.root), "--search", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert str(tmp_path / "old") in out and str(tmp_path / "new") in out and "(current)" in out
    assert main(["runs", str(ds.root), "--search", str(tmp_path), "--format", "json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert {r["run"] for r in listed} == {str(tmp_path / "old"), str(tmp_path / "new")} and all(
        r["heldout_tracks"] == held for r in listed
    )


def test_the_comparison_reports_the_suggestions_beside_bleu():
    """Comparison.lines with figures set by hand: a row per suggestion figure, old, new, difference and interval."""
    from choreo.baselines.cau.retrain import Comparison

    met = {"bleu4_steps": 0.2, "bleu4_waits": 0.3, "bleu1_steps": 0.5, "start_error_beats": 0.0}
    met |= {"length_ratio": 1.0, "nonempty_share": 1.0, "type_share": 1.0}
    cmp = Comparison(
        ["D1", "D2"],
        {"span": met},
        {"span": met},
        0.01,
        suggest={
            "old": {"hit_rate_1": 0.5, "hit_rate_5": 0.75, "actions_ratio": 0.4},
            "new": {"hit_rate_1": 0.625, "hit_rate_5": 0.75, "actions_ratio": 0.25},
            "ci95": {"hit_rate_1": [0.0, 0.25], "hit_rate_5": [0.0, 0.0], "actions_ratio": [-0.3, -0.05]},
        },
    )
    text = "\n".join(cmp.lines("old", "new"))
    assert "| suggest | hit_rate_1 | 0.500 | 0.625 | +0.125 [+0.000, +0.250] |" in text
    assert "| suggest | hit_rate_5 | 0.750 | 0.750 | +0.000 [+0.000, +0.000] |" in text
    assert "| suggest | actions_ratio | 0.400 | 0.250 | -0.150 [-0.300, -0.050] |" in text
    assert "suggest" not in "\n".join(Comparison(["D1"], {"span": met}, {"span": met}, 0.0).lines("a", "b"))


def _shuffle_labels(ds: Dataset, keep_tracks: set[str], seed: int = 0) -> None:
    """Every dance off ``keep_tracks`` gets an approved revision whose CAUs are a permutation of its type's labels."""
    from choreo.baselines.cau.data import current_dances

    rng = np.random.default_rng(seed)
    dances = [d for d in current_dances(ds) if d.track_id not in keep_tracks]
    for dt in {d.dance_type for d in dances}:
        labels = sorted({c for d in dances if d.dance_type == dt for c in d.caus})
        perm = dict(zip(labels, rng.permutation(labels)))
        for d in (d for d in dances if d.dance_type == dt):
            save_revision(
                ds,
                d.choreography_id,
                d.revision,
                [StepSpec(perm[c], n) for c, n in zip(d.caus, d.n_beats)],
                "Shuffler",
                status="approved",
                comment="labels shuffled",
            )


def test_regression_gate_on_the_release(release_grids, tmp_path, capsys):
    """Retrained on the same annotations the gate passes; on annotations whose CAU labels are shuffled it fails."""
    ds = Dataset.open(shutil.copytree(release_grids.root, tmp_path / "ds"))
    run, _ = train(ds, TrainConfig(model="ngram", n_test=5, seed=0))
    save_run(run, tmp_path / "base")
    assert (
        main(
            [
                "retrain",
                str(tmp_path / "base"),
                str(ds.root),
                "-o",
                str(tmp_path / "same"),
                "--fail-below",
                str(tmp_path / "base"),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "regression gate: passed" in out and "+0.000" in out and "0 added, 0 revised, 0 removed" in out
    # the same annotations, the same grammar: the same suggestions, a difference of 0 with a point interval
    sug = [line for line in out.splitlines() if line.startswith("| suggest |")]
    assert len(sug) == 3 and all(line.endswith("| +0.000 [+0.000, +0.000] |") for line in sug), out
    _shuffle_labels(ds, set(run.split.test))
    assert (
        main(
            [
                "retrain",
                str(tmp_path / "base"),
                str(ds.root),
                "-o",
                str(tmp_path / "worse"),
                "--fail-below",
                str(tmp_path / "base"),
            ]
        )
        == 1
    )
    out = capsys.readouterr().out
    assert "regression gate: FAILED" in out and "52 revised" in out
    assert load_run(tmp_path / "worse").split.test == run.split.test
