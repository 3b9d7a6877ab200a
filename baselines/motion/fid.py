"""FID of transitions: a motion autoencoder as the feature extractor, and the Fréchet distance of its features.

The paper (Sec. 5.4, Table 2) scores transitions by FID with "a motion
auto-encoder trained on our motion capture dataset as motion feature
extractor"; it gives no architecture, so this one is small and stated here.

Input. A window of ``window_frames`` frames (the 192 of the transition study)
as :func:`choreo.baselines.motion.train.frame_params` gives it: the rotating
joints' quaternions, the root's quaternion, horizontal velocity and height,
``P = 4 * J_rot + 7`` channels. Two things are made canonical first, so that
a feature describes the movement and not the room: the window is turned about
the vertical so its first frame's root faces the lab's +x (the heading a take
starts with is arbitrary), and each joint's first quaternion is taken with
``w >= 0`` (q and -q are one rotation; the rest of the window follows it by
hemisphere continuity). Each channel is then standardised by the training
windows' mean and standard deviation, which the run stores.

Model (shapes: B windows, P channels, T frames, H hidden, F features)::

    encoder  n_down x [Conv1d(stride 2) + ReLU]   (B, P, T) -> (B, H, T / 2^n_down)
             flatten + Linear                     -> (B, F)      the feature vector
    decoder  Linear + reshape                     (B, F) -> (B, H, T / 2^n_down)
             n_down x [upsample x2, Conv1d + ReLU], Conv1d(1) -> (B, P, T)

trained to reconstruct the standardised window (mean squared error) on the
training recordings' windows only: the held-out recordings, by file, are the
inpainting run's (:func:`choreo.baselines.motion.train.split_files` with the
same seed), so no scored window was seen by the extractor either.

FID. :func:`frechet_distance` of two feature sets; :func:`transition_fid` cuts
the held-out windows (every ``stride_frames``, all frames solved, the rule of
:func:`choreo.baselines.motion.train.transition_scores`), lets each transition
model fill their middle ``mask_frames``, and reports the distance between the
features of the real windows and of the filled ones. A model that returned the
real frames would score 0; the figure grows as the filled windows' features
drift from the real ones' distribution. The paper's figures (63.9 to 105.4)
live in its own extractor's feature space: compare the ordering, not the values.

A run is ``run.json`` (configs, skeleton layout, files, history) and
``weights.safetensors`` (weights and the standardisation): data only, never a pickle.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg
import torch
import torch.nn.functional as F
from scipy.spatial.transform import Rotation
from torch import nn

from choreo.baselines.motion.blending import Transition
from choreo.baselines.motion.clips import MotionError
from choreo.baselines.motion.inpainting import ROOT_PARAMS
from choreo.baselines.motion.io import read_run, write_run
from choreo.baselines.motion.rotations import about_z, yaw_rad
from choreo.baselines.motion.train import Recording, cut_windows, frame_params, rotating_joints, split_files

AE_FORMAT = "choreo-motion-ae/2"  # 2: the PCA-started linear path (MotionAEConfig.linear_path)


@dataclass(frozen=True)
class MotionAEConfig:
    window_frames: int = 192  # T: frames of one window [frames] (the transition study's)
    hidden: int = (
        32  # H: channels of the convolutions (64 fitted the training takes better, the held-out ones no better)
    )
    feature_dim: int = 16  # F: the feature vector (small: the held-out set has ~100 windows to estimate its covariance)
    n_down: int = 4  # stride-2 layers: T / 2^n_down frames reach the bottleneck
    kernel: int = 5  # over time [frames]
    linear_path: bool = True  # a PCA-started linear map beside the convolutions (see MotionAE)

    def __post_init__(self) -> None:
        if self.n_down < 1 or self.window_frames % (2**self.n_down):
            raise ValueError(
                f"window_frames ({self.window_frames}) must be a multiple of 2^n_down = {2**self.n_down}, n_down >= 1"
            )
        if self.feature_dim < 1 or self.hidden < 1:
            raise ValueError(f"feature_dim and hidden must be positive, got {self.feature_dim}, {self.hidden}")

    @property
    def bottleneck_frames(self) -> int:
        return self.window_frames // 2**self.n_down


@dataclass(frozen=True)
class MotionAETrainConfig:
    epochs: int = 20
    batch_size: int = 64
    lr: float = 1e-3
    stride_frames: int = 24  # between training windows [frames]
    n_test_files: int = 3  # recordings held out (the inpainting run's split with the same seed)
    seed: int = 0
    linear_lr_scale: float = 0.0  # the PCA-started linear path learns at this fraction of lr (0: it stays the PCA)
    time_reversed: bool = True  # also train on every window played backwards


class MotionAE(nn.Module):
    """(B, P, T) standardised window parameters -> (B, F) features -> (B, P, T) reconstruction.

    With ``cfg.linear_path`` (the default) a linear map runs beside the convolutions both ways and is started
    at the training windows' first ``F`` principal components (:func:`train_autoencoder` sets it), the
    convolutions' last layers at zero: the untrained model is that PCA, and training adds what the
    convolutions find beyond it. Without it, the convolutional autoencoder alone reconstructed held-out
    recordings worse than the 16-component PCA (0.47 against 0.42, standardised MSE).
    """

    def __init__(self, n_params: int, cfg: MotionAEConfig):
        super().__init__()
        self.cfg, self.n_params = cfg, n_params
        H, k, T_b = cfg.hidden, cfg.kernel, cfg.bottleneck_frames
        self.down = nn.ModuleList(
            nn.Conv1d(n_params if i == 0 else H, H, k, stride=2, padding=k // 2) for i in range(cfg.n_down)
        )
        self.to_feature = nn.Linear(H * T_b, cfg.feature_dim)
        self.from_feature = nn.Linear(cfg.feature_dim, H * T_b)
        self.up = nn.ModuleList(nn.Conv1d(H, H, k, padding=k // 2) for _ in range(cfg.n_down))
        self.out = nn.Conv1d(H, n_params, 1)
        if cfg.linear_path:
            D = n_params * cfg.window_frames
            self.lin_enc = nn.Linear(D, cfg.feature_dim)  # (B, P*T) -> (B, F)
            self.lin_dec = nn.Linear(cfg.feature_dim, D)  # (B, F) -> (B, P*T)
            nn.init.zeros_(self.to_feature.weight)
            nn.init.zeros_(self.to_feature.bias)
            nn.init.zeros_(self.out.weight)
            nn.init.zeros_(self.out.bias)
        # the standardisation travels with the weights (buffers are in the state dict)
        self.register_buffer("mean", torch.zeros(n_params, 1))
        self.register_buffer("std", torch.ones(n_params, 1))

    def init_linear(self, x_std: torch.Tensor) -> None:
        """Start the linear path at the PCA of standardised windows ``x_std`` (N, P, T)."""
        X = x_std.flatten(1).double()  # (N, P*T)
        mu = X.mean(dim=0)
        # the leading components only, by randomised SVD (Halko et al. 2011): the full SVD of a few thousand
        # 12,096-d windows took 5 minutes on one thread
        torch.manual_seed(0)
        _, _, V = torch.svd_lowrank(X - mu, q=self.cfg.feature_dim + 16, niter=6)
        V = V[:, : self.cfg.feature_dim].T  # (F, P*T)
        with torch.no_grad():
            self.lin_enc.weight.copy_(V.float())
            self.lin_enc.bias.copy_(-(V @ mu).float())
            self.lin_dec.weight.copy_(V.T.float())
            self.lin_dec.bias.copy_(mu.float())

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """(B, P, T) raw parameters -> (B, F)."""
        h = (x - self.mean) / self.std
        z = self.lin_enc(h.flatten(1)) if self.cfg.linear_path else 0.0
        for conv in self.down:
            h = F.relu(conv(h))  # (B, H, T / 2^i)
        return z + self.to_feature(h.flatten(1))  # (B, F)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """(B, F) -> (B, P, T) standardised parameters."""
        h = F.relu(self.from_feature(z)).view(z.shape[0], self.cfg.hidden, self.cfg.bottleneck_frames)
        for conv in self.up:
            h = F.relu(conv(F.interpolate(h, scale_factor=2, mode="linear", align_corners=False)))
        out = self.out(h)  # (B, P, T)
        if self.cfg.linear_path:
            out = out + self.lin_dec(z).view(z.shape[0], self.n_params, self.cfg.window_frames)
        return out

    def loss(self, x: torch.Tensor) -> torch.Tensor:
        """Mean squared reconstruction error of the standardised window (B, P, T)."""
        return F.mse_loss(self.decode(self.encode(x)), (x - self.mean) / self.std)


def window_params(quat: np.ndarray, root_mm: np.ndarray, rot: list[int]) -> np.ndarray:
    """(P, T) autoencoder input of a window ``quat`` (T, J, 4), ``root_mm`` (T, 3): heading- and sign-canonical
    (see the module docstring), then :func:`~choreo.baselines.motion.train.frame_params`."""
    q = np.array(quat, dtype=np.float64, copy=True)
    turn = about_z(-float(yaw_rad(q[:1, 0])[0]))
    q[:, 0] = (turn * Rotation.from_quat(q[:, 0])).as_quat()
    p = turn.apply(np.asarray(root_mm, dtype=np.float64))  # about z: heights are kept
    q[:, :] *= np.where(q[0, :, 3:4] < 0, -1.0, 1.0)[None]  # first frame w >= 0 for every joint
    j, r = frame_params(q, p, rot)
    return np.concatenate([j, r], axis=0)  # (4*J_rot + 7, T)


def recording_windows(
    recs: list[Recording], parents: tuple[int, ...], window_frames: int, stride_frames: int
) -> list[tuple[Recording, int]]:
    """(recording, first frame) of every window of ``window_frames`` solved frames every ``stride_frames``."""
    by_id = {r.c3d_id: r for r in recs}
    src = cut_windows(recs, parents, window_frames, stride_frames).source
    return [(by_id[cid], a) for cid, a in src]


def windows_array(
    recs: list[Recording], parents: tuple[int, ...], window_frames: int, stride_frames: int
) -> np.ndarray:
    """(N, P, T) float32 autoencoder inputs of the recordings' windows."""
    rot = rotating_joints(parents)
    out = [
        window_params(r.local_quat[a : a + window_frames], r.root_position_mm[a : a + window_frames], rot)
        for r, a in recording_windows(recs, parents, window_frames, stride_frames)
    ]
    n_p = 4 * len(rot) + ROOT_PARAMS
    return np.stack(out).astype(np.float32) if out else np.zeros((0, n_p, window_frames), np.float32)


@dataclass(kw_only=True)
class MotionAERun:
    model: MotionAE
    config: MotionAEConfig
    train_config: MotionAETrainConfig
    joints: tuple[str, ...]
    parents: tuple[int, ...]
    fps: float
    train_files: list[str] = field(default_factory=list)
    test_files: list[str] = field(default_factory=list)
    history: list[dict] = field(default_factory=list)
    train_s: float = 0.0
    n_windows: int = 0
    test_loss: float | None = None  # reconstruction error on the held-out recordings' windows (none trained on them)
    pca_test_loss: float | None = None  # the same for the training windows' PCA of as many components

    @torch.no_grad()
    def features(self, windows: np.ndarray, batch: int = 256) -> np.ndarray:
        """(N, F) features of (N, P, T) windows as :func:`window_params` gives them."""
        w = np.asarray(windows, dtype=np.float32)
        if w.ndim != 3 or w.shape[1:] != (self.model.n_params, self.config.window_frames):
            raise ValueError(
                f"windows must be (N, {self.model.n_params}, {self.config.window_frames}) for this autoencoder, "
                f"got {w.shape}"
            )
        self.model.eval()
        parts = [self.model.encode(torch.from_numpy(w[a : a + batch])).numpy() for a in range(0, len(w), batch)]
        return np.concatenate(parts).astype(np.float64) if parts else np.zeros((0, self.config.feature_dim))


def train_autoencoder(
    windows: np.ndarray,
    cfg: MotionAEConfig = MotionAEConfig(),
    tcfg: MotionAETrainConfig = MotionAETrainConfig(),
    log=None,
) -> tuple[MotionAE, list[dict], float]:
    """Train on (N, P, T) windows; returns the model, the loss per epoch and the seconds it took."""
    w = np.asarray(windows, dtype=np.float32)
    if w.ndim != 3 or len(w) < 2 or w.shape[2] != cfg.window_frames:
        raise MotionError(
            f"the autoencoder needs at least 2 windows of (P, {cfg.window_frames}) frames, got an array {w.shape}"
        )
    torch.manual_seed(tcfg.seed)
    rng = np.random.default_rng(tcfg.seed)
    model = MotionAE(w.shape[1], cfg)
    x = torch.from_numpy(w)
    model.mean.copy_(x.mean(dim=(0, 2))[:, None])
    # a channel that never moves (a joint held still in every take) would divide by zero
    model.std.copy_(x.std(dim=(0, 2))[:, None].clamp_min(1e-3))
    if cfg.linear_path:
        model.init_linear((x - model.mean) / model.std)
    linear = [p for n, p in model.named_parameters() if n.startswith("lin_")]
    rest = [p for n, p in model.named_parameters() if not n.startswith("lin_")]
    # the PCA's weights are ~1/sqrt(P*T) each: at the convolutions' rate Adam would wreck them in a few steps
    groups = [{"params": rest}] + ([{"params": linear, "lr": tcfg.lr * tcfg.linear_lr_scale}] if linear else [])
    opt = torch.optim.Adam(groups, lr=tcfg.lr)
    history: list[dict] = []
    t0 = time.perf_counter()
    for epoch in range(1, tcfg.epochs + 1):
        model.train()
        tot = 0.0
        idx = rng.permutation(len(w))
        for a in range(0, len(w), tcfg.batch_size):
            b = idx[a : a + tcfg.batch_size]
            loss = model.loss(x[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(b)
        history.append({"epoch": epoch, "train_loss": tot / len(w), "s": time.perf_counter() - t0})
        if log:
            log(f"autoencoder epoch {epoch}: reconstruction {tot / len(w):.4f}, {time.perf_counter() - t0:.0f} s")
    return model.eval(), history, time.perf_counter() - t0


def train_motion_ae(
    recs: list[Recording],
    joints: tuple[str, ...],
    parents: tuple[int, ...],
    fps: float,
    cfg: MotionAEConfig = MotionAEConfig(),
    tcfg: MotionAETrainConfig = MotionAETrainConfig(),
    test_files: list[str] | None = None,
    log=None,
) -> MotionAERun:
    """Train on the recordings outside ``test_files`` (default: :func:`split_files` with ``tcfg``'s count and seed,
    the inpainting run's split when those agree); ``recs``, ``joints``, ``parents``, ``fps`` as
    :func:`choreo.baselines.motion.train.recordings` returns them."""
    ids = [r.c3d_id for r in recs]
    if test_files is None:
        train_ids, test_ids = split_files(ids, tcfg.n_test_files, tcfg.seed)
    else:
        test_ids = sorted(test_files)
        train_ids = [i for i in sorted(ids) if i not in test_ids]
    w = windows_array([r for r in recs if r.c3d_id in train_ids], parents, cfg.window_frames, tcfg.stride_frames)
    if tcfg.time_reversed:  # a window backwards is motion too; the features should not care which way it runs
        w = np.ascontiguousarray(np.concatenate([w, w[:, :, ::-1]]))
    if log:
        log(f"autoencoder: {len(w)} training windows from {len(train_ids)} recordings; held out {test_ids}")
    model, history, secs = train_autoencoder(w, cfg, tcfg, log)
    wt = windows_array([r for r in recs if r.c3d_id in test_ids], parents, cfg.window_frames, tcfg.stride_frames)
    test_loss = pca_loss = None
    if len(wt):
        with torch.no_grad():
            test_loss = float(model.loss(torch.from_numpy(wt)))
        pca_loss = pca_reconstruction_error(w, wt, cfg.feature_dim, model.mean.numpy(), model.std.numpy())
    return MotionAERun(
        model=model,
        config=cfg,
        train_config=tcfg,
        joints=tuple(joints),
        parents=tuple(parents),
        fps=float(fps),
        train_files=train_ids,
        test_files=test_ids,
        history=history,
        train_s=secs,
        n_windows=len(w),
        test_loss=test_loss,
        pca_test_loss=pca_loss,
    )


def save_motion_ae(run: MotionAERun, out: Path) -> None:
    """``run.json`` and ``weights.safetensors`` (data only: a shared run cannot execute code on loading)."""
    meta = {
        "format": AE_FORMAT,
        "kind": "motion-autoencoder",
        "config": asdict(run.config),
        "train_config": asdict(run.train_config),
        "joints": list(run.joints),
        "parents": list(run.parents),
        "fps": run.fps,
        "train_files": run.train_files,
        "test_files": run.test_files,
        "history": run.history,
        "train_s": run.train_s,
        "n_windows": run.n_windows,
        "test_loss": run.test_loss,
        "pca_test_loss": run.pca_test_loss,
        "n_params": run.model.n_params,
    }
    write_run(out, meta, run.model.state_dict())


def load_motion_ae(path: Path) -> MotionAERun:
    """Read a run written by :func:`save_motion_ae`; raises MotionError naming the file when it is not one."""
    d = Path(path)
    meta, weights = read_run(
        d, AE_FORMAT, "a motion autoencoder", "train an autoencoder with benchmarks/bench_motion.py"
    )
    try:
        cfg = MotionAEConfig(**meta["config"])
        model = MotionAE(int(meta["n_params"]), cfg)
        model.load_state_dict(weights())
        run = MotionAERun(
            model=model.eval(),
            config=cfg,
            train_config=MotionAETrainConfig(**meta["train_config"]),
            joints=tuple(meta["joints"]),
            parents=tuple(meta["parents"]),
            fps=float(meta["fps"]),
            train_files=list(meta["train_files"]),
            test_files=list(meta["test_files"]),
            history=list(meta["history"]),
            train_s=float(meta["train_s"]),
            n_windows=int(meta["n_windows"]),
            test_loss=meta.get("test_loss"),
            pca_test_loss=meta.get("pca_test_loss"),
        )
    except (KeyError, TypeError, ValueError, RuntimeError, OSError) as exc:
        raise MotionError(
            f"{d}: the autoencoder's config or weights do not load ({type(exc).__name__}: {exc})"
        ) from None
    return run


def pca_reconstruction_error(
    train: np.ndarray, test: np.ndarray, n_components: int, mean: np.ndarray, std: np.ndarray
) -> float:
    """Standardised MSE of ``test`` windows (N, P, T) rebuilt from the first ``n_components`` principal components
    of ``train`` (torch's randomised SVD, as :meth:`MotionAE.init_linear`), both standardised by ``mean``, ``std``
    (P, 1): the linear reference an autoencoder's bottleneck of as many features should beat."""
    a = torch.from_numpy(((train - mean) / std).reshape(len(train), -1)).double()
    b = torch.from_numpy(((test - mean) / std).reshape(len(test), -1)).double()
    mu = a.mean(dim=0)
    torch.manual_seed(0)
    _, _, V = torch.svd_lowrank(a - mu, q=n_components + 16, niter=6)
    V = V[:, :n_components]  # (P*T, k)
    rebuilt = (b - mu) @ V @ V.T + mu
    return float(((rebuilt - b) ** 2).mean())


def frechet_distance(feats_a: np.ndarray, feats_b: np.ndarray) -> float:
    """Fréchet distance between Gaussians fitted to two feature sets (N_a, F) and (N_b, F).

    ``d^2 = |mu_a - mu_b|^2 + Tr(S_a + S_b - 2 (S_a S_b)^(1/2))`` with the means
    ``mu`` and the (unbiased, ``N - 1``) covariances ``S`` of each set (Heusel et
    al. 2017); the value returned is ``d^2``, as FID is reported. The matrix
    square root is scipy's ``sqrtm``; when it comes out not finite (a
    singular product, as with fewer windows than features) it is taken again
    with ``1e-6`` added to both diagonals, and the tiny imaginary part that
    rounding leaves is dropped. For 1-D sets it is
    ``(mu_a - mu_b)^2 + (sigma_a - sigma_b)^2``.
    """
    a = np.asarray(feats_a, dtype=np.float64)
    b = np.asarray(feats_b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"feature sets must be (N, F) with the same F, got shapes {a.shape} and {b.shape}")
    if len(a) < 2 or len(b) < 2:
        raise ValueError(f"a covariance needs at least 2 samples per set, got {len(a)} and {len(b)}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("feature sets hold NaN or infinite values")
    mu_a, mu_b = a.mean(axis=0), b.mean(axis=0)
    s_a = np.atleast_2d(np.cov(a, rowvar=False))
    s_b = np.atleast_2d(np.cov(b, rowvar=False))
    root = scipy.linalg.sqrtm(s_a @ s_b)
    if not np.isfinite(root).all():
        eye = 1e-6 * np.eye(len(s_a))
        root = scipy.linalg.sqrtm((s_a + eye) @ (s_b + eye))
    root = np.real(root)
    return float(np.sum((mu_a - mu_b) ** 2) + np.trace(s_a) + np.trace(s_b) - 2.0 * np.trace(root))


def transition_fid(
    ae: MotionAERun,
    recs: list[Recording],
    parents: tuple[int, ...],
    models: dict[str, Transition],
    mask_frames: int,
    stride_frames: int = 24,
) -> dict[str, dict]:
    """FID between the real held-out windows and the same windows with their middle ``mask_frames`` filled by each
    model (``ae.config.window_frames`` frames, every ``stride_frames``; see the module docstring)."""
    if tuple(parents) != tuple(ae.parents):
        raise MotionError(
            f"the autoencoder was trained on another skeleton layout ({len(ae.parents)} joints) than the recordings "
            f"({len(parents)} joints); train one on these recordings"
        )
    T = ae.config.window_frames
    if not 0 < mask_frames < T - 1:
        raise ValueError(f"the mask ({mask_frames} frames) must leave known frames on both sides of {T}")
    rot = rotating_joints(parents)
    start = (T - mask_frames) // 2
    wins = recording_windows(recs, parents, T, stride_frames)
    if len(wins) < 2:
        raise MotionError(f"{len(wins)} windows of {T} solved frames in the recordings; FID needs at least 2")
    real = np.stack(
        [window_params(r.local_quat[a : a + T], r.root_position_mm[a : a + T], rot) for r, a in wins]
    ).astype(np.float32)
    f_real = ae.features(real)
    out: dict[str, dict] = {}
    for name, model in models.items():
        filled = []
        for r, a in wins:
            q, p = model.fill(r.local_quat[a : a + T], r.root_position_mm[a : a + T], start, start + mask_frames)
            filled.append(window_params(q, p, rot))
        f = ae.features(np.stack(filled).astype(np.float32))
        out[name] = {"fid": frechet_distance(f_real, f), "n_windows": len(wins), "mask_frames": mask_frames}
    return out


def _interval(point: float, boots: list[float], level: float) -> tuple[float, float]:
    """A percentile bootstrap interval moved by the bootstrap's own bias (its mean minus ``point``): FID of a
    resample with repeated rows is biased up, so the plain percentiles can miss the estimate itself."""
    lo, hi = np.percentile(boots, [50 * (1 - level), 100 - 50 * (1 - level)])
    bias = float(np.mean(boots)) - point
    return max(0.0, float(lo) - bias), max(0.0, float(hi) - bias)


def fid_interval(
    feats_real: np.ndarray, feats_fake: np.ndarray, n_boot: int = 200, seed: int = 0, level: float = 0.95
) -> tuple[float, float, float]:
    """(FID, low, high): the Fréchet distance and a bias-corrected percentile bootstrap interval at ``level``.

    The windows are paired (window i of ``feats_fake`` is window i of ``feats_real`` filled), so each resample
    draws window indices with replacement and takes both sets' rows: the interval is of the distance, for
    these windows' variety.
    """
    a, b = np.asarray(feats_real, dtype=np.float64), np.asarray(feats_fake, dtype=np.float64)
    if len(a) != len(b):
        raise ValueError(f"paired feature sets need as many rows: {len(a)} and {len(b)}")
    rng = np.random.default_rng(seed)
    boots = []
    for _ in range(n_boot):
        i = rng.integers(0, len(a), len(a))
        boots.append(frechet_distance(a[i], b[i]))
    point = frechet_distance(a, b)
    return (point, *_interval(point, boots, level))


def halves(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Two disjoint random halves of ``n`` indices (one left out when ``n`` is odd)."""
    perm = np.random.default_rng(seed).permutation(n)
    return perm[: n // 2], perm[n // 2 : 2 * (n // 2)]


def unpaired_interval(
    feats_a: np.ndarray, feats_b: np.ndarray, n_boot: int = 200, seed: int = 0, level: float = 0.95
) -> tuple[float, float, float]:
    """(FID, low, high) of two independent sets, each resampled on its own (bias-corrected percentiles)."""
    a, b = np.asarray(feats_a, dtype=np.float64), np.asarray(feats_b, dtype=np.float64)
    rng = np.random.default_rng(seed)
    boots = [
        frechet_distance(a[rng.integers(0, len(a), len(a))], b[rng.integers(0, len(b), len(b))]) for _ in range(n_boot)
    ]
    point = frechet_distance(a, b)
    return (point, *_interval(point, boots, level))


def noise_floor(feats_real: np.ndarray, n_boot: int = 200, seed: int = 0) -> tuple[float, float, float]:
    """(FID, low, high) of the real windows' two halves (:func:`halves` by ``seed``) against each other: what two
    samples of real motion of this size score. A method's windows of one half against the real windows of the
    other (``unpaired`` in :func:`windows_fid`) score at least this; by how much more is what the fill adds."""
    f = np.asarray(feats_real, dtype=np.float64)
    h1, h2 = halves(len(f), seed)
    return unpaired_interval(f[h1], f[h2], n_boot, seed)


def windows_fid(
    ae: MotionAERun,
    windows: list[tuple[Recording, int, int, int]],
    parents: tuple[int, ...],
    methods: dict[str, Transition],
    n_boot: int = 200,
    seed: int = 0,
) -> dict[str, dict]:
    """FID with a bootstrap interval of each method's filled windows against the real ones (paired: the same
    windows), and, against the noise floor of the real windows' two halves (key ``"real halves"``), the FID of
    one half filled against the other half real (``unpaired``). ``windows``: (recording, first frame, span
    start, span end) in window frames, every window ``ae.config.window_frames`` long."""
    T = ae.config.window_frames
    rot = rotating_joints(parents)
    if len(windows) < 4:
        raise MotionError(f"{len(windows)} windows; FID with halves needs at least 4")
    real = np.stack(
        [window_params(r.local_quat[a : a + T], r.root_position_mm[a : a + T], rot) for r, a, _, _ in windows]
    )
    f_real = ae.features(real.astype(np.float32))
    fid, lo, hi = noise_floor(f_real, n_boot, seed)
    out = {
        "real halves": {
            "fid": float("nan"),
            "low": float("nan"),
            "high": float("nan"),
            "n_windows": len(windows) // 2,
            "unpaired": fid,
            "unpaired_low": lo,
            "unpaired_high": hi,
        }
    }
    for name, model in methods.items():
        filled = []
        for r, a, s, e in windows:
            q, p = model.fill(r.local_quat[a : a + T], r.root_position_mm[a : a + T], s, e)
            filled.append(window_params(q, p, rot))
        f = ae.features(np.stack(filled).astype(np.float32))
        fid, lo, hi = fid_interval(f_real, f, n_boot, seed)
        h1, h2 = halves(len(f_real), seed)
        u, ulo, uhi = unpaired_interval(f_real[h1], f[h2], n_boot, seed)
        out[name] = {
            "fid": fid,
            "low": lo,
            "high": hi,
            "n_windows": len(windows),
            "unpaired": u,
            "unpaired_low": ulo,
            "unpaired_high": uhi,
        }
    return out
