"""``choreo study create|report|import-ratings|serve`` on a tiny study of the demo dataset, bad input included."""

from __future__ import annotations

import json
import math

import krippendorff
import numpy as np
import pandas as pd
import pytest
from conftest import SONGS

from choreo.baselines.study.io import RATINGS_FILE, read_ratings, read_study
from choreo.cli import main
from choreo.schemas import validator

pytestmark = pytest.mark.slow

HEADER = "rater,trial,scale,score\n"


def ratings_csv(path, study, raters=("ann", "bo", "cy"), seed=0):
    """Every rater rates every trial on every scale: expert high, anchor low, the run between, with noise."""
    rng = np.random.default_rng(seed)
    base = {"expert": 4, "ngram": 3, "anchor": 1}
    lines = [
        f"{r},{t.trial},{sc},{int(np.clip(base[t.system] + rng.integers(-1, 2), 0, 5))}\n"
        for r in raters
        for t in study.trials
        for sc in ("matchness", "naturalness", "multimodality")
    ]
    path.write_text(HEADER + "".join(lines))
    return path


def test_create_writes_blinded_trials_with_videos(tiny_study):
    obj = json.loads((tiny_study / "study.json").read_text())
    assert not list(validator("study").iter_errors(obj))
    s = read_study(tiny_study)
    assert [x.system for x in s.systems] == ["expert", "ngram", "anchor"]
    assert len(s.trials) == 6 and {t.song for t in s.trials} == set(SONGS)
    for song in SONGS:
        assert sorted(t.blind for t in s.trials_of(song)) == ["A", "B", "C"]
    assert sorted(p.name for p in (tiny_study / "videos").iterdir()) == [f"t0{i}.mp4" for i in range(1, 7)]
    assert all(0.5 <= t.motion_share <= 1 for t in s.trials)  # the demo's clips move most of each song
    assert s.render["fps"] == 10 and s.render["width_px"] == 320


def test_import_and_report_match_the_stored_ratings(tiny_study, capsys):
    s = read_study(tiny_study)
    csv = ratings_csv(tiny_study.parent / "r.csv", s)
    assert main(["study", "import-ratings", str(tiny_study), str(csv)]) == 0
    assert "54 ratings" in capsys.readouterr().out
    assert main(["study", "report", str(tiny_study), "--format", "json", "--resamples", "300"]) == 0
    rep = json.loads(capsys.readouterr().out)
    # the figures again, from the stored file with pandas and the krippendorff package directly
    stored = pd.read_json(tiny_study / RATINGS_FILE, lines=True)
    stored["system"] = stored["trial"].map({t.trial: t.system for t in s.trials})
    want = stored.groupby(["system", "scale"])["score"].mean()
    got = {(m["system"], m["scale"]): m for m in rep["means"]}
    assert set(got) == set(want.index)
    for key, mean in want.items():
        assert got[key]["mean"] == pytest.approx(mean) and got[key]["lo"] <= mean <= got[key]["hi"]
    for scale in ("matchness", "naturalness", "multimodality"):
        data = stored[stored["scale"] == scale].pivot(index="rater", columns="trial", values="score")
        a = krippendorff.alpha(data.to_numpy(float), level_of_measurement="ordinal", value_domain=range(6))
        assert rep["krippendorff_alpha_ordinal"][scale] == pytest.approx(a)
    assert (
        rep["bootstrap"]["signature"]
        == "percentile bootstrap, 300 resamples of raters and songs, seed 0, 95% intervals"
    )
    assert rep["paper_table1"]["means"]["ChoreoNet"]["matchness"] == 3.88
    assert [r["rater"] for r in rep["raters"]] == ["ann", "bo", "cy"]
    assert main(["study", "report", str(tiny_study), "--plot", str(tiny_study.parent / "plot.html")]) == 0
    out = capsys.readouterr().out
    assert "Music Matchness" in out and "Krippendorff" in out and "ChoreoNet" in out
    assert "plotly" in (tiny_study.parent / "plot.html").read_text()[:20000].lower()


@pytest.mark.parametrize(
    "rows, match",
    [
        ("ann,t01,matchness,6\n", "line 2: score 6 is not a whole number from 0 to 5"),
        ("ann,t01,matchness,-1\n", "score -1"),
        ("ann,t01,matchness,2.5\n", "score 2.5"),
        ("ann,t01,matchness,good\n", "'good' is not a number"),
        ("ann,t99,matchness,3\n", "trial 't99' is not a trial of the study"),
        ("ann,t01,beauty,3\n", "scale 'beauty' is not one of matchness, naturalness, multimodality"),
        ("ann,t01,matchness,3\nann,t02,naturalness,4\nann,t01,matchness,2\n", "line 4: rater 'ann' has already"),
    ],
)
def test_bad_ratings_are_refused_and_nothing_written(tiny_study, capsys, rows, match):
    csv = tiny_study.parent / "bad.csv"
    csv.write_text(HEADER + rows)
    assert main(["study", "import-ratings", str(tiny_study), str(csv)]) == 2
    err = capsys.readouterr().err
    assert str(csv) in err and match in err and "nothing was written" in err
    assert not (tiny_study / RATINGS_FILE).exists() or (tiny_study / RATINGS_FILE).read_text() == ""


def test_a_rating_given_twice_across_imports_is_refused(tiny_study, capsys):
    csv = tiny_study.parent / "one.csv"
    csv.write_text(HEADER + "ann,t01,matchness,3\n")
    assert main(["study", "import-ratings", str(tiny_study), str(csv)]) == 0
    before = (tiny_study / RATINGS_FILE).read_bytes()
    assert main(["study", "import-ratings", str(tiny_study), str(csv)]) == 2
    assert "already rated trial t01 on matchness" in capsys.readouterr().err
    assert (tiny_study / RATINGS_FILE).read_bytes() == before


def test_missing_columns(tiny_study, capsys):
    csv = tiny_study.parent / "cols.csv"
    csv.write_text("rater,trial,score\nann,t01,3\n")
    assert main(["study", "import-ratings", str(tiny_study), str(csv)]) == 2
    assert "no column scale" in capsys.readouterr().err


def test_a_torn_last_line_is_dropped_not_read(tiny_study, capsys):
    csv = tiny_study.parent / "one.csv"
    csv.write_text(HEADER + "ann,t01,matchness,3\n")
    assert main(["study", "import-ratings", str(tiny_study), str(csv)]) == 0
    with open(tiny_study / RATINGS_FILE, "ab") as fh:
        fh.write(b'{"rater": "bo", "trial": "t0')  # a crash mid-write
    s = read_study(tiny_study)
    assert [r.rater for r in read_ratings(tiny_study, s)] == ["ann"]
    csv.write_text(HEADER + "bo,t01,matchness,2\n")
    assert main(["study", "import-ratings", str(tiny_study), str(csv)]) == 0
    assert [(r.rater, r.score) for r in read_ratings(tiny_study, s)] == [("ann", 3), ("bo", 2)]


def test_report_without_ratings(tiny_study, capsys):
    assert main(["study", "report", str(tiny_study)]) == 2
    assert "no ratings yet" in capsys.readouterr().err


def test_a_study_missing_its_videos_is_not_served(tiny_study, capsys):
    (tiny_study / "videos" / "t03.mp4").unlink()
    assert main(["study", "serve", str(tiny_study), "--port", "1"]) == 2
    err = capsys.readouterr().err
    assert "1 of 6 trials have no video: t03 (videos/t03.mp4)" in err


def test_a_broken_study_file(tiny_study, capsys):
    obj = json.loads((tiny_study / "study.json").read_text())
    obj["trials"][0]["system"] = "nobody"
    (tiny_study / "study.json").write_text(json.dumps(obj))
    assert main(["study", "report", str(tiny_study)]) == 2
    assert "trial t01: system 'nobody' is not one of the study's systems" in capsys.readouterr().err


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--songs", "nosuch"], "no track 'nosuch'"),
        (["--songs", "demo-waltz", "--systems", "expert,./nope"], "is not expert, anchor or a CAU run folder"),
    ],
)
def test_create_refuses_bad_input_and_writes_nothing(study_template, tmp_path, capsys, extra, match):
    out = tmp_path / "s"
    assert main(["study", "create", str(study_template / "ds"), "-o", str(out), *extra]) == 2
    assert match in capsys.readouterr().err and not out.exists()


def test_create_into_a_used_folder(study_template, capsys):
    argv = ["study", "create", str(study_template / "ds"), "-o", str(study_template / "study"), "--songs", "demo-waltz"]
    assert main(argv) == 2
    assert "is not an empty folder" in capsys.readouterr().err


def test_strict_refuses_trials_with_little_motion(study_template, tmp_path, capsys, monkeypatch):
    from choreo.baselines.study import make

    monkeypatch.setattr(make, "MIN_MOTION_SHARE", 0.95)  # the demo's dances move 65-70 % of their songs
    argv = ["study", "create", str(study_template / "ds"), "-o", str(tmp_path / "s"), "--songs", "demo-chacha"]
    assert main([*argv, "--strict", "--no-anchor"]) == 2
    err = capsys.readouterr().err
    assert "--strict: 1 trials have too little motion" in err and "under 95%" in err and "nothing written" in err
    assert not (tmp_path / "s").exists()
    assert main([*argv, "--no-anchor", "--fps", "5", "--size", "160x120"]) == 0
    assert "warning: trial t01 (demo-chacha, expert): clips move the dancer for" in capsys.readouterr().err


def test_motion_share_counts_the_moved_steps():
    from choreo.baselines.study.make import motion_share

    class D:  # two steps of 10 frames at 10 fps, the first moved by a clip
        n_frames, fps = 20, 10.0
        step_of_frame = np.repeat([0, 1], 10)
        clip_steps = (True, False)

    assert motion_share(D(), 4.0) == 0.25 and motion_share(D(), 0.5) == 1.0 and math.isfinite(motion_share(D(), 1))


def test_a_music2quater_run_is_a_system(study_template, tmp_path, capsys):
    """A tiny Music2Quater run on the demo's skeleton (trained on made-up examples: only its shape matters here)."""
    import torch

    from choreo.baselines.cau.data import N_CHANNELS
    from choreo.baselines.motion.clips import load_clip_library
    from choreo.baselines.motion.music2quater import (
        DanceExample,
        Music2QuaterConfig,
        Music2QuaterTrainConfig,
        save_music2quater,
        train_music2quater,
    )
    from choreo.baselines.motion.train import frame_params, rotating_joints
    from choreo.dataset.store import Dataset

    torch.set_num_threads(1)
    lib = load_clip_library(Dataset.open(study_template / "ds"))
    rng = np.random.default_rng(0)
    examples = []
    for k in range(4):
        q = np.tile([0.0, 0.0, 0.0, 1.0], (80, len(lib.joints), 1))
        root = np.zeros((80, 3))
        root[:, 2] = 900.0
        j, r = frame_params(q, root, rotating_joints(lib.parents))
        music = rng.normal(size=(N_CHANNELS, 80)).astype(np.float32)
        examples.append(DanceExample(name=f"D{k}", track_id=f"T-{k % 2}", music=music, joints=j, root=r))
    tcfg = Music2QuaterTrainConfig(epochs=2, batch_size=2, crop_frames=40, n_test_tracks=1, max_train_s=30)
    run = train_music2quater(
        examples, lib.joints, lib.parents, Music2QuaterConfig(hidden=8, code_dim=4, layers=1), tcfg
    )
    save_music2quater(run, tmp_path / "m2q")
    argv = ["study", "create", str(study_template / "ds"), "-o", str(tmp_path / "s"), "--songs", "demo-chacha"]
    argv += ["--systems", f"expert,m2q={tmp_path / 'm2q'}", "--no-anchor", "--fps", "5", "--size", "160x120"]
    assert main(argv) == 0, capsys.readouterr().err
    s = read_study(tmp_path / "s")
    m2q = next(t for t in s.trials if t.system == "m2q")
    assert [x.kind for x in s.systems] == ["expert", "music2quater"] and m2q.n_steps == 0
    expert = next(t for t in s.trials if t.system == "expert")
    assert m2q.motion_share == pytest.approx(expert.motion_share, abs=0.1)  # the expert's span, moved throughout


def test_exclude_flagged_leaves_out_a_rater_who_reverses_reference_and_anchor(tiny_study, capsys):
    s = read_study(tiny_study)
    csv = ratings_csv(tiny_study.parent / "r.csv", s, raters=("ann", "bo"))
    reversed_scores = {"expert": 0, "ngram": 3, "anchor": 5}
    rows = [f"dd,{t.trial},{sc},{reversed_scores[t.system]}\n" for t in s.trials for sc in ("matchness", "naturalness")]
    csv.write_text(csv.read_text() + "".join(rows))
    assert main(["study", "import-ratings", str(tiny_study), str(csv)]) == 0
    capsys.readouterr()
    assert main(["study", "report", str(tiny_study), "--format", "json", "--resamples", "50"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert {r["rater"]: (r["n_pairs"], r["n_reversed"], r["flagged"]) for r in rep["raters"]}["dd"] == (4, 4, True)
    assert rep["excluded_raters"] == [] and rep["n_raters"] == 3
    argv = ["study", "report", str(tiny_study), "--format", "json", "--resamples", "50", "--exclude-flagged"]
    assert main(argv) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["excluded_raters"] == ["dd"] and rep["n_raters"] == 2
    stored = pd.read_json(tiny_study / RATINGS_FILE, lines=True)
    stored = stored[stored["rater"] != "dd"]
    stored["system"] = stored["trial"].map({t.trial: t.system for t in s.trials})
    want = stored.groupby(["system", "scale"])["score"].mean()
    assert {(m["system"], m["scale"]): m["mean"] for m in rep["means"]} == {
        k: pytest.approx(v) for k, v in want.items()
    }
