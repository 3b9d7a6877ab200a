"""Music2Quater: the paper's direct baseline, music features straight to joint quaternions (Sec. 5.2).

The paper describes it as Tang et al.'s LSTM autoencoder with GRUs and
quaternions, and reports that its dances "collapse to a static pose after the
first few seconds"; :func:`motion_variance` measures that.

Targets. The release has no recording of a whole dance: its C3D files hold the
CAU clips (FORMAT.md: ``movement_interval.csv`` maps CAUs to frame spans of the
takes), and a dance is a CAU sequence on its music's beats. So each dance's
target motion is its sequence assembled from the clips with
:func:`choreo.baselines.motion.sequence.assemble` (time-warped onto the beats,
root continued, the pose held over waits), then resampled to ``fps``. A dance
trains only when clips move at least ``min_moved_share`` of its beats (the
release lacks ``20.c3d``, which holds most Waltz clips: those dances are mostly
held poses and are left out with the reason).

Rate. The model runs at ``fps`` = 25 by default, the rate of the music
features (:data:`choreo.baselines.cau.data.FEATURE_FPS`), so each output frame
reads one feature frame; the clips' 80 fps would triple the GRU steps on this
CPU and add nothing a variance over seconds needs. Motion frame ``k`` sits at
``start_s + k / fps`` on the music's clock and reads the 16 feature channels
interpolated at that time.

Model (B dances, T frames, C = 16 music channels, H hidden, Z code,
P = 4 * (J_rot + 1) + 3 outputs: the rotating joints' and the root's
quaternions, the root's horizontal velocity and height as in
:func:`choreo.baselines.motion.train.frame_params`)::

    encoder  Linear(C, H), GRU(H, H, layers)    (B, T, C) -> (B, T, H)
             Linear(H, Z)                         -> (B, T, Z)  the per-frame code
    decoder  GRU(Z, H, layers), Linear(H, P)      -> (B, T, P)  quaternions normalised per joint

Loss: the geodesic distance of the joint and root rotations
(:func:`choreo.baselines.motion.inpainting.geodesic_loss`) plus L1 on the
root's velocity and height; Adam, random crops of ``crop_frames``, stopped at
``epochs`` or at ``max_train_s`` seconds, whichever comes first. Dances are
held out by track (``n_test_tracks``, chosen by the seed).

A run is ``run.json`` and ``weights.safetensors``: data only, never a pickle.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial.transform import Rotation
from torch import nn

from choreo.baselines.cau.data import FEATURE_FPS, N_CHANNELS
from choreo.baselines.motion.clips import MotionError
from choreo.baselines.motion.inpainting import geodesic_loss
from choreo.baselines.motion.io import read_run, write_run
from choreo.baselines.motion.rotations import geodesic_rad
from choreo.baselines.motion.train import HEIGHT_MM, VELOCITY_MM, frame_params, rotating_joints

M2Q_FORMAT = "choreo-music2quater/1"
ROOT_EXTRA = 3  # root horizontal velocity (2) and height (1) per frame


@dataclass(frozen=True)
class Music2QuaterConfig:
    fps: float = float(FEATURE_FPS)  # output motion rate [frames/s]
    hidden: int = 128  # H
    code_dim: int = 64  # Z
    layers: int = 2  # GRU layers of the encoder and of the decoder

    def __post_init__(self) -> None:
        if not self.fps > 0 or self.hidden < 1 or self.code_dim < 1 or self.layers < 1:
            raise ValueError(f"fps, hidden, code_dim and layers must be positive, got {self}")


@dataclass(frozen=True)
class Music2QuaterTrainConfig:
    epochs: int = 60
    max_train_s: float = 240.0  # stop after this much training [s]: the documented budget is minutes on the CPU
    batch_size: int = 16
    crop_frames: int = 250  # training crops [frames]: 10 s at 25 fps
    lr: float = 1e-3
    n_test_tracks: int = 5  # tracks whose dances are held out
    min_moved_share: float = 0.8  # a dance trains when clips move at least this share of its beats
    seed: int = 0


@dataclass(frozen=True, kw_only=True)
class DanceExample:
    """One dance: its music read at the motion frames and its target motion."""

    name: str
    track_id: str
    music: np.ndarray  # (C, T) float32 music features at the motion frames
    joints: np.ndarray  # (4*J_rot, T) float32 rotating joints' quaternions
    root: np.ndarray  # (7, T) float32 root quaternion, velocity / VELOCITY_MM, height / HEIGHT_MM

    @property
    def n_frames(self) -> int:
        return int(self.music.shape[1])


class Music2Quater(nn.Module):
    """(B, T, C) music features -> (B, T, P) motion parameters (see the module docstring)."""

    def __init__(self, n_rot_joints: int, cfg: Music2QuaterConfig):
        super().__init__()
        self.cfg, self.n_rot_joints = cfg, n_rot_joints
        self.n_out = 4 * (n_rot_joints + 1) + ROOT_EXTRA
        self.inp = nn.Linear(N_CHANNELS, cfg.hidden)
        self.encoder = nn.GRU(cfg.hidden, cfg.hidden, cfg.layers, batch_first=True)
        self.to_code = nn.Linear(cfg.hidden, cfg.code_dim)
        self.decoder = nn.GRU(cfg.code_dim, cfg.hidden, cfg.layers, batch_first=True)
        self.out = nn.Linear(cfg.hidden, self.n_out)
        self.register_buffer("music_mean", torch.zeros(N_CHANNELS))
        self.register_buffer("music_std", torch.ones(N_CHANNELS))

    def forward(self, music: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, T, C) -> ((B, 4*(J_rot+1), T) unit quaternions, rotating joints then the root; (B, 3, T) root rest)."""
        x = (music - self.music_mean) / self.music_std
        h, _ = self.encoder(F.relu(self.inp(x)))  # (B, T, H)
        z = self.to_code(h)  # (B, T, Z)
        d, _ = self.decoder(z)  # (B, T, H)
        y = self.out(d).transpose(1, 2)  # (B, P, T)
        B, _, T = y.shape
        nq = 4 * (self.n_rot_joints + 1)
        q = y[:, :nq].reshape(B, self.n_rot_joints + 1, 4, T)
        q = q / q.norm(dim=2, keepdim=True).clamp_min(1e-6)
        return q.reshape(B, nq, T), y[:, nq:]


def music_at_frames(features: np.ndarray, start_s: float, n_frames: int, fps: float) -> np.ndarray:
    """(C, n_frames) of ``features`` (C, n) at FEATURE_FPS read at ``start_s + k / fps`` (linear, held at the ends)."""
    f = np.asarray(features, dtype=np.float64)
    t = (start_s + np.arange(n_frames) / fps) * FEATURE_FPS
    src = np.arange(f.shape[1], dtype=np.float64)
    return np.stack([np.interp(t, src, row) for row in f]).astype(np.float32)


def dance_examples(ds, fps: float, min_moved_share: float = 0.8, log=None):
    """(examples, skeleton joints, parents, what was left out with why) of the dataset's dances with music features.

    See the module docstring for the targets. Raises MotionError when no dance can train.
    """
    from choreo.baselines.cau.data import load_corpus
    from choreo.baselines.motion.clips import load_clip_library
    from choreo.baselines.motion.sequence import assemble, resample, step_timings

    dances, music, skipped = load_corpus(ds)
    lib = load_clip_library(ds)
    rot = rotating_joints(lib.parents)
    out = []
    for d in dances:
        if not d.has_music:
            continue  # load_corpus listed it
        try:
            timings = step_timings(list(zip(d.caus, d.n_beats)), music[d.track_id].grid_s, int(d.start_beat))
            motion = assemble(timings, lib)
        except MotionError as exc:
            skipped.append(f"{d.name}: {exc}")
            continue
        moved = sum(n for n, m in zip(d.n_beats, motion.clip_steps) if m) / max(d.total_beats, 1)
        if moved < min_moved_share:
            skipped.append(f"{d.name}: clips move {moved:.0%} of its beats (< {min_moved_share:.0%}); left out")
            continue
        motion = resample(motion, fps)
        j, r = frame_params(motion.local_quat, motion.root_position_mm, rot)
        m = music_at_frames(music[d.track_id].features, motion.start_s, motion.n_frames, fps)
        out.append(DanceExample(name=d.name, track_id=d.track_id, music=m, joints=j, root=r))
        if log:
            log(f"{d.name}: {motion.n_frames} frames, clips move {moved:.0%} of its beats")
    if not out:
        raise MotionError(f"{ds.root}: no dance with music features and clip motion to train Music2Quater on")
    return out, lib.joints, lib.parents, skipped


def split_tracks(examples: list[DanceExample], n_test: int, seed: int) -> tuple[list[str], list[str]]:
    """(train, test) track ids: ``n_test`` tracks held out, chosen by the seed."""
    tracks = sorted({e.track_id for e in examples})
    if n_test >= len(tracks):
        raise MotionError(f"{len(tracks)} tracks cannot hold out {n_test} and still train on some")
    rng = np.random.default_rng(seed)
    test = sorted(rng.choice(tracks, size=n_test, replace=False).tolist()) if n_test else []
    return [t for t in tracks if t not in test], test


def _crops(examples: list[DanceExample], crop: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """(example, first frame) crops, about one per ``crop`` frames of each dance, at random starts."""
    out = []
    for i, e in enumerate(examples):
        for _ in range(max(1, int(np.ceil(e.n_frames / crop)))):
            out.append((i, int(rng.integers(0, max(1, e.n_frames - crop + 1)))))
    return [out[k] for k in rng.permutation(len(out))]


def _batch(examples: list[DanceExample], crops: list[tuple[int, int]], crop: int):
    """(B, T, C) music, (B, 4*(J_rot+1), T) quaternion targets, (B, 3, T) root targets, (B, T) valid frames."""
    n = min(crop, max(examples[i].n_frames - a for i, a in crops))
    B = len(crops)
    e0 = examples[crops[0][0]]
    mus = np.zeros((B, n, e0.music.shape[0]), np.float32)
    q = np.zeros((B, e0.joints.shape[0] + 4, n), np.float32)
    q[:, 3::4] = 1.0  # padding: identity rotations, weighted out below
    rest = np.zeros((B, ROOT_EXTRA, n), np.float32)
    valid = np.zeros((B, n), np.float32)
    for b, (i, a) in enumerate(crops):
        e = examples[i]
        k = min(n, e.n_frames - a)
        mus[b, :k] = e.music[:, a : a + k].T
        q[b, :, :k] = np.concatenate([e.joints[:, a : a + k], e.root[:4, a : a + k]])
        rest[b, :, :k] = e.root[4:, a : a + k]
        valid[b, :k] = 1.0
    return torch.from_numpy(mus), torch.from_numpy(q), torch.from_numpy(rest), torch.from_numpy(valid)


def _loss(model: Music2Quater, batch) -> torch.Tensor:
    mus, q, rest, valid = batch
    pq, pr = model(mus)
    w = valid / valid.mean()
    return geodesic_loss(pq, q, w) + ((pr - rest).abs().sum(dim=1) * w).mean()


@dataclass(kw_only=True)
class Music2QuaterRun:
    model: Music2Quater
    config: Music2QuaterConfig
    train_config: Music2QuaterTrainConfig
    joints: tuple[str, ...]
    parents: tuple[int, ...]
    train_tracks: list[str] = field(default_factory=list)
    test_tracks: list[str] = field(default_factory=list)
    history: list[dict] = field(default_factory=list)
    train_s: float = 0.0

    @torch.no_grad()
    def generate(self, music: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Music (C, T) at the motion frames -> ((T, J, 4) local quaternions, (T, 3) root positions [mm]).

        End sites get the identity; the root walks from the origin by the predicted velocity.
        """
        m = np.asarray(music, dtype=np.float32)
        if m.ndim != 2 or m.shape[0] != N_CHANNELS:
            raise ValueError(f"music must be ({N_CHANNELS}, n_frames) features, got shape {m.shape}")
        self.model.eval()
        pq, pr = self.model(torch.from_numpy(m.T.copy())[None])
        pq, pr = pq[0].numpy().astype(np.float64), pr[0].numpy().astype(np.float64)  # (4*(J_rot+1), T), (3, T)
        T = m.shape[1]
        rot = rotating_joints(self.parents)
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (T, len(self.joints), 1))
        qq = pq.T.reshape(T, len(rot) + 1, 4)
        quat[:, rot] = qq[:, :-1]
        quat[:, 0] = qq[:, -1]
        root = np.zeros((T, 3))
        root[:, :2] = np.cumsum(pr[:2].T * VELOCITY_MM, axis=0)
        root[:, 2] = pr[2] * HEIGHT_MM
        return quat, root


def train_music2quater(
    examples: list[DanceExample],
    joints: tuple[str, ...],
    parents: tuple[int, ...],
    cfg: Music2QuaterConfig = Music2QuaterConfig(),
    tcfg: Music2QuaterTrainConfig = Music2QuaterTrainConfig(),
    log=None,
) -> Music2QuaterRun:
    """Train on the examples of the tracks :func:`split_tracks` does not hold out (see the module docstring)."""
    train_ids, test_ids = split_tracks(examples, tcfg.n_test_tracks, tcfg.seed)
    train = [e for e in examples if e.track_id in train_ids]
    torch.manual_seed(tcfg.seed)
    rng = np.random.default_rng(tcfg.seed)
    model = Music2Quater(len(rotating_joints(parents)), cfg)
    allm = np.concatenate([e.music for e in train], axis=1)
    model.music_mean.copy_(torch.from_numpy(allm.mean(axis=1)))
    model.music_std.copy_(torch.from_numpy(allm.std(axis=1)).clamp_min(1e-3))
    opt = torch.optim.Adam(model.parameters(), lr=tcfg.lr)
    history: list[dict] = []
    t0 = time.perf_counter()
    for epoch in range(1, tcfg.epochs + 1):
        model.train()
        crops = _crops(train, tcfg.crop_frames, rng)
        tot, n = 0.0, 0
        for a in range(0, len(crops), tcfg.batch_size):
            batch = _batch(train, crops[a : a + tcfg.batch_size], tcfg.crop_frames)
            loss = _loss(model, batch)
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 1.0)  # GRUs over hundreds of frames: keep a step bounded
            opt.step()
            k = len(crops[a : a + tcfg.batch_size])
            tot, n = tot + float(loss.detach()) * k, n + k
        history.append({"epoch": epoch, "train_loss": tot / n, "s": time.perf_counter() - t0})
        if log:
            log(f"music2quater epoch {epoch}: loss {tot / n:.4f}, {time.perf_counter() - t0:.0f} s")
        if time.perf_counter() - t0 > tcfg.max_train_s:
            break
    return Music2QuaterRun(
        model=model.eval(),
        config=cfg,
        train_config=tcfg,
        joints=tuple(joints),
        parents=tuple(parents),
        train_tracks=train_ids,
        test_tracks=test_ids,
        history=history,
        train_s=time.perf_counter() - t0,
    )


def motion_variance(quat: np.ndarray, rotating: list[int]) -> np.ndarray:
    """(len(rotating),) variance over frames of each joint's rotation [rad^2]: the mean squared geodesic distance of
    its frames (n, J, 4) to the joint's mean rotation (scipy's ``Rotation.mean``). 0 is a joint that never moves."""
    q = np.asarray(quat, dtype=np.float64)
    if q.ndim != 3 or q.shape[-1] != 4 or q.shape[0] < 1:
        raise ValueError(f"quat must be (n_frames, n_joints, 4) with at least one frame, got shape {q.shape}")
    out = []
    for j in rotating:
        mean = Rotation.from_quat(q[:, j]).mean().as_quat()
        out.append(np.mean(geodesic_rad(q[:, j], mean[None]) ** 2))
    return np.asarray(out)


def variance_over_time(quat: np.ndarray, rotating: list[int], fps: float, segment_s: float = 5.0) -> np.ndarray:
    """(n_segments,) :func:`motion_variance` averaged over joints in consecutive ``segment_s`` spans (the last may be
    shorter; a still pose scores 0 in every span after it sets in)."""
    n = max(1, int(round(segment_s * fps)))
    T = np.asarray(quat).shape[0]
    return np.array([motion_variance(quat[a : a + n], rotating).mean() for a in range(0, T, n) if T - a >= 2])


def variance_report(run: Music2QuaterRun, examples: list[DanceExample], segment_s: float = 5.0) -> list[dict]:
    """Per dance: motion variance [rad^2] of the generated and the target rotations, over the whole dance, its first
    ``segment_s`` and the spans after it."""
    rot = rotating_joints(run.parents)
    out = []
    for e in examples:
        gq, _ = run.generate(e.music)
        tq = np.tile([0.0, 0.0, 0.0, 1.0], gq.shape[:1] + (len(run.joints), 1))
        tq[:, rot] = e.joints.T.reshape(e.n_frames, len(rot), 4)
        row = {"name": e.name, "track_id": e.track_id, "n_frames": e.n_frames}
        for key, q in (("generated", gq), ("target", tq)):
            seg = variance_over_time(q, rot, run.config.fps, segment_s)
            row[key] = {
                "all": float(motion_variance(q, rot).mean()),
                "first": float(seg[0]),
                "later": float(seg[1:].mean()) if len(seg) > 1 else float("nan"),
            }
        out.append(row)
    return out


def save_music2quater(run: Music2QuaterRun, out: Path) -> None:
    """``run.json`` and ``weights.safetensors`` (data only: a shared run cannot execute code on loading)."""
    meta = {
        "format": M2Q_FORMAT,
        "kind": "music2quater",
        "config": asdict(run.config),
        "train_config": asdict(run.train_config),
        "joints": list(run.joints),
        "parents": list(run.parents),
        "train_tracks": run.train_tracks,
        "test_tracks": run.test_tracks,
        "history": run.history,
        "train_s": run.train_s,
        "n_rot_joints": run.model.n_rot_joints,
    }
    write_run(out, meta, run.model.state_dict())


def load_music2quater(path: Path) -> Music2QuaterRun:
    """Read a run written by :func:`save_music2quater`; raises MotionError naming the file when it is not one."""
    d = Path(path)
    meta, weights = read_run(
        d, M2Q_FORMAT, "a Music2Quater run", "train Music2Quater with benchmarks/bench_motion.py --music2quater"
    )
    try:
        cfg = Music2QuaterConfig(**meta["config"])
        model = Music2Quater(int(meta["n_rot_joints"]), cfg)
        model.load_state_dict(weights())
        return Music2QuaterRun(
            model=model.eval(),
            config=cfg,
            train_config=Music2QuaterTrainConfig(**meta["train_config"]),
            joints=tuple(meta["joints"]),
            parents=tuple(meta["parents"]),
            train_tracks=list(meta["train_tracks"]),
            test_tracks=list(meta["test_tracks"]),
            history=list(meta["history"]),
            train_s=float(meta["train_s"]),
        )
    except (KeyError, TypeError, ValueError, RuntimeError, OSError) as exc:
        raise MotionError(f"{d}: the run's config or weights do not load ({type(exc).__name__}: {exc})") from None
