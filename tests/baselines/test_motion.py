"""Music to dance motion: rotations, time warp, root continuation, holds, metrics, BVH, the player page, synthesize."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from choreo.baselines.motion.blending import BlendConfig, LinearBlend, apply_transitions
from choreo.baselines.motion.clips import ClipLibrary, ClipMotion, MotionError, beat_anchors, load_clip_library
from choreo.baselines.motion.export import continuous_euler
from choreo.baselines.motion.metrics import foot_sliding_mm_s, geodesic_per_frame, velocity_jumps
from choreo.baselines.motion.rotations import geodesic_rad, slerp, yaw_rad
from choreo.baselines.motion.sequence import StepTiming, assemble, continue_root, resample, step_timings, warp_frames
from choreo.cli import main

pytestmark = pytest.mark.slow  # training, clusters, servers or pipelines: minutes in all

JOINTS = ("Hips", "Spine", "Head")
PARENTS = (-1, 0, 1)
OFFSETS = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 300.0], [0.0, 0.0, 400.0]])


def z_quat(angles_rad) -> np.ndarray:
    return Rotation.from_rotvec(np.outer(np.atleast_1d(angles_rad), [0.0, 0.0, 1.0])).as_quat()


def counting_clip(cau: str, n_frames: int, beat_frames, step_mm: float = 0.0, yaw: float = 0.0) -> ClipMotion:
    """Spine turned about z by 0.01 rad per frame (so the angle tells the frame), the root walking along its heading."""
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n_frames, 3, 1))
    q[:, 1] = z_quat(0.01 * np.arange(n_frames))
    q[:, 0] = z_quat(np.full(n_frames, yaw))
    root = np.zeros((n_frames, 3))
    root[:, 0] = np.cos(yaw) * step_mm * np.arange(n_frames)
    root[:, 1] = np.sin(yaw) * step_mm * np.arange(n_frames)
    root[:, 2] = 900.0
    return ClipMotion(f"{cau}@x", cau, q, root, 80.0, np.asarray(beat_frames, dtype=float), "even")


def library(*clips: ClipMotion, problems=None) -> ClipLibrary:
    return ClipLibrary({c.cau: c for c in clips}, JOINTS, PARENTS, OFFSETS, 80.0, problems or {})


# -- rotations -------------------------------------------------------------------------------


def test_slerp_on_known_rotations():
    a, b = z_quat(0.0)[0], z_quat(np.pi / 2)[0]
    half = slerp(a, b, 0.5)
    assert np.isclose(Rotation.from_quat(half).magnitude(), np.pi / 4)
    assert np.allclose(Rotation.from_quat(half).as_rotvec(), [0, 0, np.pi / 4])
    assert np.allclose(slerp(a, b, 0.0), a) and np.isclose(geodesic_rad(slerp(a, b, 1.0), b), 0.0, atol=1e-12)
    # -b is the same rotation: slerp takes the short way whichever sign it gets
    assert np.isclose(geodesic_rad(slerp(a, -b, 0.5), half), 0.0, atol=1e-12)
    # against scipy's own Slerp on a generic pair, at many fractions
    r = Rotation.from_euler("ZXY", [[10, 20, 30], [-70, 50, 100]], degrees=True)
    t = np.linspace(0, 1, 7)
    ours = slerp(r[0].as_quat()[None], r[1].as_quat()[None], t[:, None])[:, 0]
    assert np.allclose(geodesic_rad(ours, Slerp([0, 1], r)(t).as_quat()), 0.0, atol=1e-9)


@pytest.mark.parametrize(
    "rotvec, angle", [([0, 0, 0], 0.0), ([np.pi / 2, 0, 0], np.pi / 2), ([0, 0, np.pi], np.pi), ([0, 0.3, 0.4], 0.5)]
)
def test_geodesic_distance_on_known_rotations(rotvec, angle):
    q = Rotation.from_rotvec(rotvec).as_quat()
    ident = np.array([0.0, 0.0, 0.0, 1.0])
    assert np.isclose(geodesic_rad(ident, q), angle)
    assert np.isclose(geodesic_rad(q, ident), angle) and np.isclose(geodesic_rad(q, -q), 0.0, atol=1e-7)


def test_geodesic_per_frame_scores_only_masked_frames_and_checks_input():
    true = np.tile([0.0, 0.0, 0.0, 1.0], (4, 2, 1))
    pred = true.copy()
    pred[1:3, 0] = z_quat([0.2, 0.2])  # joint 0 off by 0.2 rad on frames 1, 2; joint 1 exact
    mask = np.array([False, True, True, False])
    assert np.isclose(geodesic_per_frame(pred, true, mask), 0.1)
    with pytest.raises(ValueError, match="4 axes|the last of 4"):
        geodesic_per_frame(pred[..., :3], true[..., :3], mask)
    with pytest.raises(ValueError, match="at least one frame"):
        geodesic_per_frame(pred, true, np.zeros(4, dtype=bool))


# -- sequence to motion ----------------------------------------------------------------------


def test_time_warp_puts_the_clips_beats_on_the_music_beats():
    clip = counting_clip("A", 81, [0, 30, 50])  # uneven beats in the clip
    beats = np.array([1.0, 1.5, 2.0, 2.5])  # the step's three beats and its end [s]
    assert np.allclose(warp_frames(clip, beats, beats), [0, 30, 50, 80])
    # through the whole assembly at 80 fps: the spine's angle reads the clip frame shown at each time
    d = assemble([StepTiming("A", beats)], library(clip), fps=80.0)
    spine = Rotation.from_quat(d.local_quat[:, 1]).as_rotvec()[:, 2]
    for t, frame in ((1.0, 0), (1.5, 30), (2.0, 50)):
        k = int(round((t - d.start_s) * 80))
        assert np.isclose(spine[k], 0.01 * frame, atol=1e-9), (t, spine[k])
    # halfway between beats 1 and 2 (1.75 s) the clip is halfway between its frames 30 and 50
    assert np.isclose(spine[int(round(0.75 * 80))], 0.40, atol=1e-9)


def test_beat_anchors_take_reliable_kinematic_beats_else_even():
    anchors, src = beat_anchors(80, 4, np.array([1.0, 22.0, 39.0, 64.0]), 80.0, tolerance_s=0.1)
    assert np.allclose(anchors, [1, 22, 39, 64]) and src == "kinematic"
    # 21 is 1 frame from beat 1's even frame 20: taken; 70 is 10 frames from 60, beyond 0.1 s = 8 frames: not
    anchors, src = beat_anchors(80, 4, np.array([21.0, 70.0]), 80.0, tolerance_s=0.1)
    assert np.allclose(anchors, [0, 21, 40, 60]) and src == "mixed"
    anchors, src = beat_anchors(80, 2, np.zeros(0), 80.0)
    assert np.allclose(anchors, [0, 40]) and src == "even"


def test_root_continuation_keeps_position_and_heading():
    root = np.array([[500.0, 200.0, 900.0], [500.0, 210.0, 905.0]])  # walking along +y (heading 90 degrees)
    quat = z_quat([np.pi / 2, np.pi / 2])
    pos, q, turn = continue_root(root, quat, np.array([0.0, 0.0]), 0.0)
    assert np.isclose(turn, -np.pi / 2)
    assert np.allclose(pos[0], [0, 0, 900]) and np.allclose(pos[1], [10, 0, 905])  # now walks along +x, heights kept
    assert np.allclose(yaw_rad(q), 0.0)


def test_assembly_continues_the_root_across_junctions_and_holds_over_nil():
    a = counting_clip("A", 81, [0, 40], step_mm=5.0, yaw=0.0)
    b = counting_clip("B", 81, [0, 40], step_mm=5.0, yaw=np.pi / 2)  # recorded facing another way, elsewhere
    b = ClipMotion(
        b.clip_id, b.cau, b.local_quat, b.root_position_mm + [3000.0, -2000.0, 0.0], 80.0, b.beat_frames, "even"
    )
    steps = step_timings([("A", 2), ("NIL", 1), ("B", 2), ("X-9-9", 1)], np.arange(0, 10) * 0.5, 0)
    d = assemble(steps, library(a, b, problems={"X-9-9": "no clip in the clips table"}), fps=80.0)
    assert d.clip_steps == (True, False, True, False)
    step = np.linalg.norm(np.diff(d.root_position_mm[:, :2], axis=0), axis=1)
    assert (
        step.max() < 10.0
    )  # no jump anywhere: at most one frame's walk (5 mm per clip frame, here 5 mm per output frame)
    yaw = np.degrees(yaw_rad(d.local_quat[:, 0]))
    assert np.abs(yaw).max() < 1e-6  # B walks on in A's direction
    nil = d.step_of_frame == 1
    assert np.ptp(d.root_position_mm[nil], axis=0).max() == 0.0  # the NIL holds the pose
    assert len(d.junctions) == 1 and d.step_of_frame[d.junctions[0]] == 2
    assert any("X-9-9" in n and "held" in n for n in d.notes)


def test_a_sequence_without_any_clip_is_refused():
    with pytest.raises(MotionError, match="no step of the sequence has a clip"):
        assemble(step_timings([("Q-1-1", 2)], np.arange(5.0), 0), library(counting_clip("A", 10, [0, 5])))


def test_blending_fills_the_junction_and_resampling_keeps_the_clock():
    a = counting_clip("A", 81, [0, 40])
    b = ClipMotion(
        "B@x", "B", np.tile(z_quat(2.0)[None], (81, 3, 1)), np.full((81, 3), 900.0), 80.0, np.array([0.0, 40.0]), "even"
    )
    d = assemble(step_timings([("A", 2), ("B", 2)], np.arange(0, 6) * 0.5, 0), library(a, b), fps=80.0)
    j = d.junctions[0]
    raw_jump = geodesic_rad(d.local_quat[j - 1, 1], d.local_quat[j, 1])
    blended = apply_transitions(d, LinearBlend(BlendConfig(16)))
    steps = geodesic_rad(blended.local_quat[1:, 1], blended.local_quat[:-1, 1])
    assert raw_jump > 1.0 and steps[j - 10 : j + 10].max() < raw_jump / 8
    r = resample(blended, 30.0)
    assert r.n_frames == int(np.ceil(d.n_frames * 30 / 80)) and r.start_s == d.start_s


# -- metrics -----------------------------------------------------------------------------------


def test_velocity_jumps_and_foot_sliding_on_known_motion():
    n = 40
    c = np.zeros((n, 2, 3))
    c[:, :, 0] = (10.0 * np.arange(n))[:, None]  # 10 mm per frame = 800 mm/s at 80 fps
    c[20:, :, 0] += 100.0  # a jump between frames 19 and 20
    vj = velocity_jumps(c, 80.0, [20])
    assert np.isclose(vj.within_clips_mm_s, 0.0) and np.isclose(vj.at_junctions_mm_s, 8000.0) and vj.n_junctions == 1
    joints = ("LToe", "RToe")
    feet = np.zeros((n, 2, 3))
    feet[:, 0, 0] = 5.0 * np.arange(n)  # the left toe slides on the floor at 400 mm/s, the right one stands
    assert np.isclose(foot_sliding_mm_s(feet, joints, 80.0), 200.0)
    feet[:, 1, 2] = 300.0  # the right foot lifted: only the sliding one is in contact
    assert np.isclose(foot_sliding_mm_s(feet, joints, 80.0), 400.0)


# -- BVH angles ------------------------------------------------------------------------------


def test_continuous_euler_never_jumps_and_keeps_each_rotation():
    t = np.linspace(0, 4 * np.pi, 400)
    r = Rotation.from_rotvec(np.stack([1.6 * np.sin(t), 2.9 * np.cos(0.7 * t), 3.0 * np.sin(0.5 * t)], axis=1))
    e = r.as_euler("ZXY", degrees=True)[:, None]
    assert np.abs(np.diff(e, axis=0)).max() > 180  # the principal angles wrap
    c = continuous_euler(e)
    assert np.abs(np.diff(c, axis=0)).max() < 180
    again = Rotation.from_euler("ZXY", c[:, 0], degrees=True)
    assert np.allclose((again.inv() * r).magnitude(), 0.0, atol=1e-9)


# -- synthesize on the demo --------------------------------------------------------------------


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The demo with the Waltz's features, one Waltz clip removed, and an n-gram CAU run trained on it."""
    from choreo.baselines.cau.train import TrainConfig, save_run, train
    from choreo.dataset.demo import build_demo
    from choreo.dataset.mocap.clips import delete_clip
    from choreo.dataset.music.pipeline import run_features

    root = tmp_path_factory.mktemp("motion")
    ds = build_demo(root / "ds")
    run_features(ds, ["demo-waltz"], workers=1)
    run, _ = train(ds, TrainConfig(model="ngram", n_test=0))
    save_run(run, root / "cau")
    delete_clip(ds, "W-2-1@demo-W")  # a CAU the dance uses, now without a clip
    music = next(p for p in (root / "ds" / "audio").iterdir())
    return root, ds, music


@pytest.fixture(scope="module")
def synthesized(demo_run):
    """``choreo synthesize`` run once on a Waltz: (exit code, stdout, stderr, output directory, the music)."""
    import contextlib
    import io

    import soundfile as sf

    from choreo.dataset.demo import DEMO_TRACKS, synth_audio

    root, _, _ = demo_run
    wav = root / "waltz.wav"
    sf.write(wav, synth_audio(DEMO_TRACKS[0]), 22050)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(
            ["synthesize", str(wav), "--dance-type", "W", "--cau", str(root / "cau"), "-o", str(root / "out")]
            + ["--video", str(root / "out" / "dance.mp4")]
        )
    return rc, out.getvalue(), err.getvalue(), root / "out", wav


def test_synthesize_writes_every_file_and_names_the_caus_without_clips(synthesized):
    rc, stdout, stderr, out, _ = synthesized
    assert rc == 0, stderr
    assert {p.name for p in out.iterdir()} == {"sequence.json", "dance.bvh", "joints.c3d", "dance.html", "dance.mp4"}
    seq = json.loads((out / "sequence.json").read_text())
    assert len(seq) == 1 and seq[0]["dance_type"] == "W" and len(seq[0]["movements"]) == len(seq[0]["durations"]) > 0
    assert "W-2-1" in seq[0]["movements"]  # the n-gram's greedy Waltz uses it
    assert re.search(r"warning: W-2-1: no usable clip \(no clip in the clips table\); the pose is held", stderr)
    # without a motion run the default is the best method on the real-junction table that needs none
    assert "beat alignment" in stdout and "junctions by cubic over 32 frames (best on the real-junction table" in stdout
    assert "cuts chosen within 16 frames" in stdout
    at, ends = (
        float(x) for x in re.search(r"at junctions (\d+) mm/s, at the transitions' ends (\d+) mm/s", stdout).groups()
    )
    assert at >= 0 and ends >= 0, stdout
    from choreo.dataset.mocap.io import read_c3d

    c3d = read_c3d(out / "joints.c3d")
    assert "LWrist" in c3d.labels and c3d.frame_rate_hz == 30.0


def test_the_synthesized_bvh_parses_with_bvhio_and_never_jumps(synthesized):
    import bvhio

    out = synthesized[3]
    text = (out / "dance.bvh").read_text()
    b = bvhio.readAsBvh(str(out / "dance.bvh"))
    layout = b.Root.layout()
    names = [j.Name for j, _, _ in layout]
    assert names[0] == "Hips" and "LKnee" in names and b.FrameCount > 100
    assert all(len(j.Keyframes) == b.FrameCount for j, _, _ in layout)
    rows = np.array([line.split() for line in text.split("Frame Time:")[1].strip().splitlines()[1:]], dtype=float)
    assert rows.shape[0] == b.FrameCount
    rot = rows[:, 3:]  # after the root's three position channels every channel is an angle
    assert np.abs(np.diff(rot, axis=0)).max() < 180.0
    # bvhio's reading of the first joint's angles, in the order its CHANNELS line gives, is the rotation meant
    order = "".join(
        c[0] for c in re.search(r"ROOT Hips\s*\{\s*OFFSET[^\n]*\n\s*CHANNELS 6 (.*)", text).group(1).split()[3:]
    )
    hips = np.array([[k.Rotation.x, k.Rotation.y, k.Rotation.z, k.Rotation.w] for k in layout[0][0].Keyframes])
    ours = Rotation.from_euler(order, rows[:, 3:6], degrees=True).as_quat()
    assert np.allclose(geodesic_rad(hips, ours), 0.0, atol=1e-4)
    # each joint's order keeps its middle angle off +-90, where the order locks and readers show flips
    from choreo.baselines.motion.export import euler_report
    from choreo.dataset.mocap.io import parse_bvh

    rep = euler_report(parse_bvh(text))
    assert rep["near_lock"] == 0 and rep["max_excess_deg"] < 30, rep  # a flip swings 90-180 degrees


def test_the_player_page_is_self_contained_and_follows_the_audio_clock(synthesized):
    page = (synthesized[3] / "dance.html").read_text()
    assert re.search(r'<audio id="audio" controls[^>]* src="data:audio/wav;base64,', page)
    assert "http://" not in page and "https://" not in page and "fetch(" not in page
    data = json.loads(re.search(r'<script id="motion" type="application/json">(.*?)</script>', page, re.S).group(1))
    assert data["n_frames"] == len(data["frames"]) == len(data["step_of_frame"]) and len(data["frames"][0]) == len(
        data["joints"]
    )
    assert "audio.currentTime" in page and "requestAnimationFrame" in page


def test_the_video_shows_the_figure_moving_in_step_with_the_music(synthesized):
    import imageio_ffmpeg

    rc, out, _, root, wav = synthesized
    assert rc == 0 and f"video: {root / 'dance.mp4'}" in out
    first_step = re.search(r"steps from ([0-9.]+) s", out)
    lead = round(float(first_step.group(1)) * 30)  # the music plays from 0 s; the figure waits for the dance
    reader = imageio_ffmpeg.read_frames(str(root / "dance.mp4"))
    meta = next(reader)
    # keep only the frames compared below (all of them as floats would be gigabytes): the first, the last before the
    # dance, and in the dance every 30th with the one 15 frames before it
    frames, n = {}, 0
    for n, f in enumerate(reader, start=1):
        i = n - 1
        if i in (0, lead - 1) or (i >= lead + 15 and (i - lead) % 30 in (0, 15)):
            frames[i] = np.frombuffer(f, np.uint8).reshape(480, 640, 3).astype(float)
    assert meta["size"] == (640, 480) and meta["fps"] == 30.0
    assert "aac" in meta.get("audio_codec", "") or "Audio: aac" in subprocess_probe(root / "dance.mp4")
    assert lead > 10 and n > lead + 300
    assert np.abs(frames[lead - 1] - frames[0]).mean() < 1.0  # held before the dance (up to the codec's noise)
    moved = [np.abs(frames[k] - frames[k - 15]).mean() for k in range(lead + 30, n, 30)]
    assert np.median(moved) > 1.0  # in the dance the figure moves


def subprocess_probe(path) -> str:
    """ffmpeg's description of the file's streams (it prints them on stderr)."""
    import subprocess

    import imageio_ffmpeg

    return subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(path)], capture_output=True, text=True).stderr


def test_without_an_encoder_video_is_refused_after_the_other_files(
    demo_run, synthesized, tmp_path, capsys, monkeypatch
):
    import sys

    root, _, _ = demo_run
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if it were not installed
    argv = ["synthesize", str(synthesized[4]), "--dance-type", "W", "--cau", str(root / "cau"), "-o", str(tmp_path)]
    assert main(argv + ["--video", str(tmp_path / "d.mp4")]) == 2
    assert "imageio-ffmpeg" in capsys.readouterr().err
    assert (tmp_path / "dance.bvh").is_file() and (tmp_path / "dance.html").is_file()
    assert not (tmp_path / "d.mp4").exists() and not list(tmp_path.glob("*.tmp*"))


def test_synthesize_bad_input_exits_2_with_a_clear_message(demo_run, synthesized, tmp_path, capsys):
    root, _, _ = demo_run
    wav = synthesized[4]
    assert (
        main(
            [
                "synthesize",
                str(tmp_path / "none.wav"),
                "--dance-type",
                "W",
                "--cau",
                str(root / "cau"),
                "-o",
                str(tmp_path / "o"),
            ]
        )
        == 2
    )
    assert "none.wav" in capsys.readouterr().err
    (tmp_path / "song.xyz").write_bytes(b"x")
    assert (
        main(
            [
                "synthesize",
                str(tmp_path / "song.xyz"),
                "--dance-type",
                "W",
                "--cau",
                str(root / "cau"),
                "-o",
                str(tmp_path / "o"),
            ]
        )
        == 2
    )
    assert "embeds" in capsys.readouterr().err
    assert (
        main(["synthesize", str(wav), "--dance-type", "W", "--cau", str(tmp_path / "norun"), "-o", str(tmp_path / "o")])
        == 2
    )
    assert "no run.json" in capsys.readouterr().err
    empty = tmp_path / "empty"
    from choreo.dataset.store import Dataset

    Dataset.create(empty)
    assert (
        main(
            [
                "synthesize",
                str(wav),
                "--dance-type",
                "W",
                "--cau",
                str(root / "cau"),
                "--ds",
                str(empty),
                "-o",
                str(tmp_path / "o"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "no CAU has a usable clip" in err and "Traceback" not in err


def test_clip_library_names_unsolvable_skeletons(demo_run, tmp_path):
    from choreo.dataset.store import Dataset

    _, ds, _ = demo_run
    copy = tmp_path / "ds"
    shutil.copytree(ds.root, copy)
    ds2 = Dataset.open(copy)
    files = ds2.read("c3d_files").set_index("c3d_id")
    (copy / files.loc["demo-C", "path"]).write_bytes(b"not a c3d file")
    lib = load_clip_library(ds2)
    assert "W-0-1" in lib.clips and "C-0-1" not in lib.clips
    assert "could not be solved" in lib.problems["C-0-1"] and "demo-C" in lib.problems["C-0-1"]


# -- the inpainting model -----------------------------------------------------------------------

SYN_PARENTS = (-1, 0, 1, 2)  # root, two rotating joints, an end site


def synthetic_recording(seed: int, n: int = 420):
    """Joints swinging 0.8 rad at a 24-frame period with a random phase; the root walking and swaying.

    Linear blending over 16 frames cuts the swing's arc; a model can read the phase from the context.
    """
    from choreo.baselines.motion.train import Recording

    rng = np.random.default_rng(seed)
    t = np.arange(n)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 4, 1))
    for j, axis in ((1, [1.0, 0, 0]), (2, [0, 1.0, 0])):
        angle = 0.8 * np.sin(2 * np.pi * t / 24 + rng.uniform(0, 2 * np.pi))
        q[:, j] = Rotation.from_rotvec(np.outer(angle, axis)).as_quat()
    root = np.stack([3.0 * t, 50 * np.sin(2 * np.pi * t / 48), 900 + 20 * np.sin(2 * np.pi * t / 24)], axis=1)
    return Recording(f"syn{seed}", q, root, np.ones(n, dtype=bool))


def test_geodesic_loss_agrees_with_scipy():
    import torch

    from choreo.baselines.motion.inpainting import geodesic_loss

    r1 = Rotation.from_rotvec([[0, 0, 0.5], [1.0, 0, 0], [0, 2.0, 0.5]])
    r2 = Rotation.from_rotvec([[0, 0, 0.0], [1.0, 0, 0], [0, -1.0, 0.0]])
    q1 = torch.tensor(r1.as_quat().T[None])  # (1, 4, 3): one joint, 3 frames
    q2 = torch.tensor(-r2.as_quat().T[None])  # the other sign: the same rotations
    expected = (r1.inv() * r2).magnitude().mean()  # one joint: the sum over joints is that joint
    assert np.isclose(float(geodesic_loss(q1, q2)), expected, atol=1e-6)
    assert np.isclose(float(geodesic_loss(q1, q1)), 0.0, atol=1e-5)


@pytest.fixture(scope="module")
def tiny_run():
    import torch

    from choreo.baselines.motion.inpainting import InpaintConfig
    from choreo.baselines.motion.train import InpaintRun, InpaintTrainConfig, cut_windows, train_windows

    torch.set_num_threads(1)
    cfg = InpaintConfig(
        window_frames=48,
        mask_frames=16,
        embed_dim=16,
        coder_layers=2,
        coder_width=16,
        coder_kernel=5,
        unet_depth=2,
        unet_channels=8,
    )
    tcfg = InpaintTrainConfig(epochs=10, batch_size=16, lr=3e-3, stride_frames=5, seed=0)
    train = cut_windows([synthetic_recording(s) for s in range(4)], SYN_PARENTS, 48, 5)
    valid = cut_windows([synthetic_recording(9)], SYN_PARENTS, 48, 12)
    model, history, secs = train_windows(train, valid, cfg, tcfg)
    return InpaintRun(
        model=model,
        config=cfg,
        train_config=tcfg,
        joints=("Hips", "A", "B", "B_end"),
        parents=SYN_PARENTS,
        fps=80.0,
        train_files=["syn0"],
        test_files=["syn20"],
        history=history,
        train_s=secs,
    )


def test_tiny_inpainting_lowers_the_loss_and_beats_blending(tiny_run):
    from choreo.baselines.motion.train import transition_scores

    h = tiny_run.history
    assert h[0]["epoch"] == 0 and h[1]["epoch"] == 1  # epoch 0: the untrained model, which starts from the blend
    assert (
        h[-1]["train_loss"] < 0.6 * h[1]["train_loss"]
        and min(x["valid_loss"] for x in h[1:]) < 0.8 * h[0]["valid_loss"]
    )
    held_out = [synthetic_recording(20)]
    s = transition_scores(
        held_out, SYN_PARENTS, {"blend": LinearBlend(BlendConfig(16)), "inpaint": tiny_run.transition()}, 48, 16, 12
    )
    assert s["blend"]["n_windows"] == s["inpaint"]["n_windows"] > 20
    assert s["inpaint"]["geodesic_rad"] < 0.9 * s["blend"]["geodesic_rad"], s


def test_validation_recordings_are_held_out_by_file(monkeypatch):
    """The epoch a run keeps is chosen on recordings it never trained on; with few recordings, blocks of the
    training ones validate."""
    import torch

    from choreo.baselines.motion import train as train_mod
    from choreo.baselines.motion.inpainting import InpaintConfig
    from choreo.baselines.motion.train import InpaintTrainConfig, train_inpainting

    torch.set_num_threads(1)
    cfg = InpaintConfig(
        window_frames=48, mask_frames=16, embed_dim=8, coder_layers=1, coder_width=8, unet_depth=1, unet_channels=4
    )

    class FakeDataset:
        root = "syn"

        def manifest(self):
            return type("Manifest", (), {"revision": 7})()

    def split(n_recs: int, **tc):
        recs = [synthetic_recording(s, n=120) for s in range(n_recs)]
        monkeypatch.setattr(
            train_mod, "recordings", lambda ds, log=None: (recs, ("H", "A", "B", "E"), SYN_PARENTS, 80.0, [])
        )
        tcfg = InpaintTrainConfig(epochs=1, batch_size=8, stride_frames=24, seed=0, **tc)
        return train_inpainting(FakeDataset(), cfg, tcfg)

    run = split(8, n_test_files=1, n_valid_files=2)
    assert len(run.train_files) == 5 and len(run.valid_files) == 2 and len(run.test_files) == 1
    assert not (
        set(run.train_files) & set(run.valid_files) or set(run.test_files) & set(run.train_files + run.valid_files)
    )
    assert run.n_windows == {"train": 5 * 4, "valid": 2 * 4}  # 120 frames: 48-frame windows at 0, 24, 48, 72
    assert [h["epoch"] for h in run.history] == [0, 1] and run.dataset_revision == 7
    few = split(4, n_test_files=1, n_valid_files=2)  # 3 left to train on: too few to give 2 away
    assert few.valid_files == [] and len(few.train_files) == 3
    assert few.n_windows["train"] + few.n_windows["valid"] == 3 * 4


def test_a_motion_run_is_saved_as_data_and_loads_back(tiny_run, demo_run, tmp_path):
    from choreo.baselines.motion.synthesize import choose_transition
    from choreo.baselines.motion.train import load_motion_run, save_motion_run

    save_motion_run(tiny_run, tmp_path / "run")
    assert {p.name for p in (tmp_path / "run").iterdir()} == {"run.json", "weights.safetensors"}
    back = load_motion_run(tmp_path / "run")
    rec = synthetic_recording(30)
    a = tiny_run.transition().fill(rec.local_quat[:48], rec.root_position_mm[:48], 16, 32)
    b = back.transition().fill(rec.local_quat[:48], rec.root_position_mm[:48], 16, 32)
    assert np.allclose(a[0], b[0]) and np.allclose(a[1], b[1])
    root, _, _ = demo_run
    with pytest.raises(MotionError, match="not a motion run of this toolkit"):
        load_motion_run(root / "cau")
    with pytest.raises(MotionError, match="no run.json"):
        load_motion_run(tmp_path / "nothing")
    # a run of another skeleton: the dance is still made, with the cubic fill, and the note says why
    notes: list[str] = []
    model, how = choose_transition("best", tmp_path / "run", JOINTS, PARENTS, 80.0, 32, notes)
    assert model.model is None and "cubic" in how and "another skeleton layout" in notes[0] and "not used" in notes[0]
    model, how = choose_transition("inpainting", tmp_path / "run", JOINTS, PARENTS, 80.0, 32, notes)
    assert model.model is None and "no usable motion run" in notes[-1]
    # with the run's real-junction table, 'best' takes what ranks first there
    from choreo.baselines.motion.io import write_json

    write_json(tmp_path / "run" / "junctions.json", {"best": "inpainting", "rows": []})
    model, how = choose_transition("best", tmp_path / "run", ("Hips", "A", "B", "B_end"), SYN_PARENTS, 80.0, 16, [])
    assert model.model is not None and model.mask_frames == 16 and "best on the real-junction table" in how
    write_json(tmp_path / "run" / "junctions.json", {"best": "slerp", "rows": []})
    model, how = choose_transition("best", tmp_path / "run", ("Hips", "A", "B", "B_end"), SYN_PARENTS, 80.0, 16, [])
    assert isinstance(model, LinearBlend) and how.startswith("slerp over 16 frames")


def test_masked_frames_start_from_the_blend_of_their_neighbours():
    import torch

    from choreo.baselines.motion.inpainting import lerp_fill

    x = torch.tensor([[[0.0, 2.0, 99.0, 99.0, 99.0, 10.0, 12.0]]])  # frames 2-4 masked, between 2 and 10
    mask = torch.tensor([[False, False, True, True, True, False, False]])
    assert torch.allclose(lerp_fill(x, mask), torch.tensor([[[0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0]]]))


def test_the_cubic_fill_carries_the_motion_into_the_gap():
    import torch

    from choreo.baselines.motion.inpainting import cubic_fill, lerp_fill

    t = torch.arange(40, dtype=torch.float64)
    mask = ((t >= 15) & (t < 32))[None]  # 17 frames masked, known frames 14 and 32 either side
    line = (3.0 * t - 7.0)[None, None]
    for w in (0.0, 0.4, 1.0):  # a straight line stays straight, whatever the tangent weight
        assert torch.allclose(cubic_fill(line, mask, tangent_weight=w), line)
    wave = torch.sin(2 * torch.pi * t / 24)[None, None]  # the gap holds most of a swing's period
    assert torch.allclose(cubic_fill(wave, mask, tangent_weight=0.0), lerp_fill(wave, mask))
    full = cubic_fill(wave, mask, slope_frames=1, tangent_weight=1.0)[0, 0]
    straight = lerp_fill(wave, mask)[0, 0]
    # with the measured velocity the curve leaves frame 14 about as the swing arrived there (the slope of frames
    # 13 -> 14) and reaches frame 32 as the swing goes on (32 -> 33); the line leaves and arrives at its own slope
    for k, v in ((14, wave[0, 0, 14] - wave[0, 0, 13]), (31, wave[0, 0, 33] - wave[0, 0, 32])):
        assert abs(full[k + 1] - full[k] - v) < 0.2 * abs(straight[k + 1] - straight[k] - v)
    err = {
        w: float((cubic_fill(wave, mask, tangent_weight=w) - wave)[mask[:, None].expand_as(wave)].abs().mean())
        for w in (0.0, 0.4, 1.0)
    }
    assert err[1.0] < err[0.4] < err[0.0], err  # on a smooth swing the measured velocity is right, and helps


@pytest.mark.browser
def test_the_page_plays_in_chromium_and_the_skeleton_follows_the_audio_clock(synthesized):
    """Play, seek, and read which frame the canvas drew: it is the frame at the audio's current time; nothing is
    fetched."""
    import os

    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None
    if sync_playwright is None or not os.path.exists(chromium):
        why = "playwright is not installed" if sync_playwright is None else f"Chromium not found at {chromium}"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(why)
        pytest.skip(why)
    page_path = synthesized[3] / "dance.html"
    requests: list[str] = []
    with sync_playwright() as pw:
        b = pw.chromium.launch(
            executable_path=chromium,
            headless=True,
            args=["--no-sandbox", "--disable-gpu", "--autoplay-policy=no-user-gesture-required", "--no-first-run"],
        )
        page = b.new_page()
        page.on("request", lambda r: requests.append(r.url))
        page.goto(page_path.as_uri())
        page.wait_for_function("window.__frame !== undefined")
        state = (
            "() => [audio.currentTime, window.__frame, M.start_s, M.fps, M.n_frames, "
            "document.getElementById('view').toDataURL()]"
        )
        page.evaluate("audio.currentTime = 8.0")
        page.wait_for_function("Math.abs(audio.currentTime - 8.0) < 0.01 && window.__frame === frameAt(8.0)")
        t0, f0, start_s, fps, n, img0 = page.evaluate(state)
        assert f0 == max(0, min(n - 1, int((t0 - start_s) * fps)))
        page.evaluate("audio.play()")
        page.wait_for_function("audio.currentTime > 9.0", timeout=20_000)
        page.evaluate("audio.pause()")
        page.wait_for_timeout(200)  # a frame or two: the drawing catches up with the paused clock
        t1, f1, _, _, _, img1 = page.evaluate(state)
        b.close()
    assert t1 > 9.0 and f1 == max(0, min(n - 1, int((t1 - start_s) * fps))) and f1 > f0
    assert img1 != img0  # the skeleton moved on the canvas
    assert all(u.startswith(("file:", "data:")) for u in requests), requests
