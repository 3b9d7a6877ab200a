"""AppTest: the Preview fills the junctions with a motion run when one is found or given, and falls back to the blend
with a warning naming the run when it does not load or fits another skeleton."""

from __future__ import annotations

import base64
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from streamlit.testing.v1 import AppTest

from choreo.dataset.choreography import latest, steps_of
from choreo.dataset.demo import DEMO_TRACKS
from choreo.dataset.store import Dataset

pytestmark = pytest.mark.slow  # training, clusters, servers or pipelines: minutes in all

APP = str(Path(__file__).resolve().parents[2] / "annotator" / "app.py")
TINY = dict(
    window_frames=48, mask_frames=16, embed_dim=16, coder_layers=2, coder_width=16, coder_kernel=5, unet_depth=2
)


@pytest.fixture(scope="module")
def demo_motion_run(demo_template, tmp_path_factory) -> Path:
    """A tiny inpainting run trained for two epochs on the demo's recordings (its skeleton layout and 80 fps)."""
    import torch

    from choreo.baselines.motion.inpainting import InpaintConfig
    from choreo.baselines.motion.train import InpaintTrainConfig, save_motion_run, train_inpainting

    torch.set_num_threads(1)
    cfg = InpaintConfig(**TINY, unet_channels=8)
    tcfg = InpaintTrainConfig(epochs=2, batch_size=16, stride_frames=24, n_test_files=0, seed=0)
    run = train_inpainting(Dataset.open(demo_template), cfg, tcfg)
    out = tmp_path_factory.mktemp("motion-runs") / "inpaint"
    save_motion_run(run, out)
    return out


def other_layout_run(out: Path) -> Path:
    """An untrained run of a four-joint skeleton: it loads, but not onto the demo's clips."""
    from choreo.baselines.motion.inpainting import InpaintConfig, InpaintModel
    from choreo.baselines.motion.train import InpaintRun, InpaintTrainConfig, save_motion_run

    cfg = InpaintConfig(**TINY, unet_channels=8)
    run = InpaintRun(
        model=InpaintModel(2, cfg),
        config=cfg,
        train_config=InpaintTrainConfig(),
        joints=("Hips", "A", "B", "B_end"),
        parents=(-1, 0, 1, 2),
        fps=80.0,
    )
    save_motion_run(run, out)
    return out


def preview(ds_root: Path, monkeypatch, runs: Path) -> AppTest:
    """The Annotate page's Preview of the demo's first dance, with ``runs`` as $CHOREO_RUNS."""
    monkeypatch.setenv("CHOREO_RUNS", str(runs))
    monkeypatch.setattr(sys, "argv", ["app.py", str(ds_root)])
    at = AppTest.from_file(APP, default_timeout=90)
    at.run()
    at.switch_page("screens/annotate.py").run()
    return ok(at.radio(key="view").set_value("Preview").run())


def ok(at: AppTest) -> AppTest:
    assert not at.exception, [e.message for e in at.exception]
    return at


def shown_figure(at: AppTest) -> dict:
    """The plotly figure inside the synced player (the page's one iframe)."""
    src = at.get("iframe")[0].proto.srcdoc
    m = re.search(r"const fig = (\{.*?\});\nconst fps", src, re.S)
    assert m, "the synced player carries no figure"
    return json.loads(m.group(1))


def values(v) -> np.ndarray:
    """A plotly JSON array: a list, or a typed array (``{"dtype", "bdata"}``, base64)."""
    if isinstance(v, dict):
        return np.frombuffer(base64.b64decode(v["bdata"]), dtype=v["dtype"]).astype(np.float64)
    return np.asarray(v, dtype=np.float64)


def skeleton_frames(fig: dict) -> np.ndarray:
    """(frames, joints, 3): each animation frame's joint markers [mm]."""
    return np.array([[values(f["data"][0][ax]) for ax in "xyz"] for f in fig["frames"]]).transpose(0, 2, 1)


def dance_s(ds: Dataset, track_id: str) -> tuple[str, float]:
    ch = latest(ds.read("choreographies"))
    row = ch[ch["track_id"] == track_id].iloc[0]
    n_beats = steps_of(ds.read("steps"), row["choreography_id"], int(row["revision"]))["n_beats"].sum()
    bpm = next(w.bpm for w in DEMO_TRACKS if w.track_id == track_id)
    return str(row["name"]), float(n_beats) * 60.0 / bpm


def test_a_motion_run_under_runs_fills_the_junctions_and_the_toggle_compares_with_the_blend(
    demo, demo_motion_run, monkeypatch, tmp_path
):
    runs = tmp_path / "runs"
    runs.mkdir()
    (runs / "cau").mkdir()  # a CAU run sorts first: the Preview passes it over
    (runs / "cau" / "run.json").write_text(json.dumps({"format": 2}))
    run = runs / "inpaint"
    run.symlink_to(demo_motion_run, target_is_directory=True)
    at = preview(demo.root, monkeypatch, runs)
    assert at.text_input(key="preview_motion_run").value == str(run)
    from choreo.annotator.views.model_draft import find_runs

    assert find_runs() == [runs / "cau"]  # the Model draft lists the CAU run only, not the motion run
    assert not at.main.warning, [w.value for w in at.main.warning]
    captions = [c.value for c in at.caption]
    # the run has no real-junction table yet (``choreo motion evaluate --write``): the best known method, the cubic
    # fill, as `choreo synthesize` gives it, and the caption says which
    assert any("junctions filled by cubic over" in c for c in captions), captions
    learned = shown_figure(at)
    name, duration_s = dance_s(demo, "demo-chacha")
    assert learned["layout"]["title"]["text"].startswith(name)
    names = [int(f["name"]) for f in learned["frames"]]
    assert len(names) > 100 and max(names) == pytest.approx(duration_s * 25, abs=4)
    pts = skeleton_frames(learned)
    assert np.isfinite(pts).all() and np.ptp(pts, axis=0).max() > 100.0  # the skeleton moves [mm]

    ok(at.toggle(key="preview_learned").set_value(False).run())
    captions = [c.value for c in at.caption]
    assert any("0.2 s linear blend at each junction" in c for c in captions), captions
    assert not any("learned transitions of" in c for c in captions)
    blend = skeleton_frames(shown_figure(at))
    n = min(len(blend), len(pts))
    assert np.abs(blend[:n] - pts[:n]).max() > 10.0  # another way of joining the clips [mm]


def test_a_run_that_does_not_load_or_fits_another_skeleton_warns_and_shows_the_blend(demo, monkeypatch, tmp_path):
    runs = tmp_path / "runs"
    broken = runs / "broken"
    broken.mkdir(parents=True)
    (broken / "run.json").write_text(json.dumps({"format": "choreo-motion-run/1", "config": {}}))
    at = preview(demo.root, monkeypatch, runs)
    warnings = [w.value for w in at.main.warning]
    assert len(warnings) == 1 and warnings[0].startswith(f"Motion run {broken}: the run's config"), warnings
    assert "do not load" in warnings[0] and "linear blend instead" in warnings[0]
    assert any("0.2 s linear blend at each junction" in c.value for c in at.caption)
    assert len(shown_figure(at)["frames"]) > 100

    other = other_layout_run(tmp_path / "four-joints")
    ok(at.text_input(key="preview_motion_run").input(str(other)).run())
    warnings = [w.value for w in at.main.warning]
    assert len(warnings) == 1 and f"Motion run {other}" in warnings[0], warnings
    assert "another skeleton layout (4 joints" in warnings[0] and "20 joints" in warnings[0]
    assert any("0.2 s linear blend at each junction" in c.value for c in at.caption)
    assert len(shown_figure(at)["frames"]) > 100
