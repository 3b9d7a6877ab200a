"""Training the inpainting model on windows of solved recordings, its saved runs, and the transition study.

Data. Every stored C3D file the dataset can solve is one recording: its local
joint rotations and root at the capture rate. A training window is
``window_frames`` consecutive frames, every ``stride_frames``, in which every
rotating joint and the root are solved; recordings are held out by file (the
``n_test_files`` chosen by the seed), so no test window shares a take with a
training one. The validation set that ReduceLROnPlateau watches, and that picks
the epoch a run keeps, is held out by file too (``n_valid_files`` more recordings):
windows of the training takes themselves (tried first, every ``valid_every``-th
block of them) rated epochs that were worse than the untrained model on unseen
recordings. With too few recordings for that, those blocks validate.

Parameters per frame: the rotating joints' quaternions (end sites and the root
excluded), made hemisphere-continuous in time; the root's quaternion, its
horizontal velocity [mm/frame] / ``VELOCITY_MM`` and its height [mm] /
``HEIGHT_MM``. The two sub-models are trained together on the sum of their
losses; their weights are disjoint, so each sees its own loss's gradient
(Adam scales per weight), and one plateau schedule decays both.

A run is ``run.json`` (configs, skeleton layout, held-out files, history) and
``weights.safetensors``: data only, never a pickle.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from choreo.baselines.motion.blending import BlendConfig, LinearBlend, Transition
from choreo.baselines.motion.clips import MotionError
from choreo.baselines.motion.inpainting import ROOT_PARAMS, InpaintConfig, InpaintModel, geodesic_loss
from choreo.baselines.motion.io import RUN_FORMAT, read_run, write_run
from choreo.baselines.motion.metrics import geodesic_per_frame
from choreo.baselines.motion.rotations import hemisphere_continuous
from choreo.dataset.mocap.gaps import hold_nearest

VELOCITY_MM = 10.0  # root speed unit [mm/frame]: 0.8 m/s at 80 fps
HEIGHT_MM = 1000.0  # root height unit [mm]


@dataclass(frozen=True)
class InpaintTrainConfig:
    epochs: int = 12
    batch_size: int = 48
    lr: float = 1e-3
    plateau_patience: int = 5  # ReduceLROnPlateau patience [epochs]
    plateau_factor: float = 0.7
    stride_frames: int = 48  # between training windows [frames]
    n_test_files: int = 3  # recordings held out for evaluation
    n_valid_files: int = 3  # recordings held out for validation and the choice of epoch
    valid_every: int = 10  # with too few recordings for n_valid_files: every n-th block of training windows validates
    seed: int = 0
    max_train_windows: int | None = None  # cap (chosen by the seed), for quick runs
    context_weight: float = 0.1  # loss weight of the context frames against the masked ones (the paper: 1)


@dataclass(frozen=True)
class Recording:
    c3d_id: str
    local_quat: np.ndarray  # (n, J, 4)
    root_position_mm: np.ndarray  # (n, 3) [mm]
    solved: np.ndarray  # (n,) bool: every rotating joint and the root solved


@dataclass
class Windows:
    joints: np.ndarray  # (N, 4*J_rot, T) float32
    root: np.ndarray  # (N, 7, T) float32
    source: list[tuple[str, int]]  # (c3d_id, first frame) of each window


def rotating_joints(parents: tuple[int, ...]) -> list[int]:
    """Joints whose rotation moves something: not the root (its own sub-model), not end sites."""
    has_child = {p for p in parents if p >= 0}
    return [j for j, p in enumerate(parents) if p >= 0 and j in has_child]


def frame_params(quat: np.ndarray, root_mm: np.ndarray, rot: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """((4*J_rot, T), (7, T)) model parameters of a window ``quat`` (T, J, 4), ``root_mm`` (T, 3)."""
    q = hemisphere_continuous(quat)
    joints = q[:, rot].reshape(q.shape[0], -1).T  # (4*J_rot, T)
    vel = np.diff(root_mm[:, :2], axis=0, prepend=root_mm[:1, :2])
    vel[0] = vel[1] if len(vel) > 1 else 0.0
    root = np.concatenate([q[:, 0], vel / VELOCITY_MM, root_mm[:, 2:3] / HEIGHT_MM], axis=1).T  # (7, T)
    return joints.astype(np.float32), root.astype(np.float32)


def recordings(
    ds, c3d_ids: list[str] | None = None, log=None
) -> tuple[list[Recording], tuple[str, ...], tuple[int, ...], float, list[str]]:
    """Solved recordings of the dataset's stored C3D files (the skeleton layout, frame rate and what was skipped, with
    why)."""
    from choreo.dataset.mocap.io import MocapError
    from choreo.dataset.mocap.skeleton_store import load_skeleton

    files = ds.read("c3d_files")
    ids = sorted(c3d_ids if c3d_ids is not None else files.loc[files["sha256"].notna(), "c3d_id"])
    out, skipped = [], []
    layout, fps = None, None
    for cid in ids:
        try:
            m = load_skeleton(ds, cid)
        except MocapError as exc:
            skipped.append(f"{cid}: {exc}")
            continue
        if layout is None:
            layout, fps = (m.joints, m.parents), m.frame_rate_hz
        if (m.joints, m.parents) != layout or m.frame_rate_hz != fps:
            skipped.append(f"{cid}: another skeleton layout or frame rate ({m.frame_rate_hz} Hz)")
            continue
        rot = [0] + rotating_joints(m.parents)
        solved = np.isfinite(m.local_quat[:, rot]).all(axis=(1, 2)) & np.isfinite(m.root_position_mm).all(axis=1)
        q = m.local_quat.copy()
        for j in range(
            q.shape[1]
        ):  # end sites and short gaps: nearest solved frame (windows with gaps are skipped anyway)
            q[:, j] = hold_nearest(q[:, j], np.isfinite(q[:, j]).all(axis=1), np.array([0.0, 0.0, 0.0, 1.0]))
        root = hold_nearest(m.root_position_mm, np.isfinite(m.root_position_mm).all(axis=1), np.zeros(3))
        out.append(Recording(cid, q, root, solved))
        if log:
            log(f"{cid}: {m.n_frames} frames, {solved.mean():.0%} solved")
    if layout is None:
        raise MotionError(
            f"{ds.root}: no C3D file could be solved into a skeleton" + (f" ({skipped[0]})" if skipped else "")
        )
    return out, layout[0], layout[1], float(fps), skipped


def cut_windows(recs: list[Recording], parents: tuple[int, ...], window_frames: int, stride_frames: int) -> Windows:
    rot = rotating_joints(parents)
    J, R, src = [], [], []
    for r in recs:
        ok = np.concatenate([[0], np.cumsum(~r.solved)])  # unsolved frames before each index
        for a in range(0, r.local_quat.shape[0] - window_frames + 1, stride_frames):
            if ok[a + window_frames] - ok[a]:
                continue
            j, rt = frame_params(r.local_quat[a : a + window_frames], r.root_position_mm[a : a + window_frames], rot)
            J.append(j)
            R.append(rt)
            src.append((r.c3d_id, a))
    n_j = 4 * len(rot)
    return Windows(
        np.stack(J) if J else np.zeros((0, n_j, window_frames), np.float32),
        np.stack(R) if R else np.zeros((0, ROOT_PARAMS, window_frames), np.float32),
        src,
    )


def split_files(ids: list[str], n_test: int, seed: int) -> tuple[list[str], list[str]]:
    """(train, test) recordings: ``n_test`` held out, chosen by the seed."""
    if n_test >= len(ids):
        raise MotionError(f"{len(ids)} recordings cannot hold out {n_test} and still train on some")
    rng = np.random.default_rng(seed)
    test = sorted(rng.choice(sorted(ids), size=n_test, replace=False).tolist()) if n_test else []
    return [i for i in sorted(ids) if i not in test], test


@dataclass(kw_only=True)
class InpaintRun:
    model: InpaintModel
    config: InpaintConfig
    train_config: InpaintTrainConfig
    joints: tuple[str, ...]
    parents: tuple[int, ...]
    fps: float
    train_files: list[str] = field(default_factory=list)
    valid_files: list[str] = field(default_factory=list)
    test_files: list[str] = field(default_factory=list)
    history: list[dict] = field(default_factory=list)
    train_s: float = 0.0
    n_windows: dict = field(default_factory=dict)
    dataset_revision: int | None = None

    def transition(self) -> "InpaintTransition":
        return InpaintTransition(self.model, self.config, self.parents)


class InpaintTransition:
    """A trained model as a :class:`~choreo.baselines.motion.blending.Transition`."""

    def __init__(self, model: InpaintModel, cfg: InpaintConfig, parents: tuple[int, ...]):
        self.model, self.cfg, self.parents = model.eval(), cfg, parents
        self.context_frames, self.mask_frames = cfg.window_frames, cfg.mask_frames
        self.rot = rotating_joints(parents)

    @torch.no_grad()
    def fill(self, quat: np.ndarray, root_mm: np.ndarray, start: int, end: int) -> tuple[np.ndarray, np.ndarray]:
        T = self.cfg.window_frames
        if quat.shape[0] != T or (start, end) != (self.cfg.mask_start, self.cfg.mask_start + self.cfg.mask_frames):
            raise ValueError(
                f"the model fills frames [{self.cfg.mask_start}, {self.cfg.mask_start + self.cfg.mask_frames}) of {T}, "
                f"not [{start}, {end}) of {quat.shape[0]}"
            )
        j, r = frame_params(quat, root_mm, self.rot)
        mask = torch.zeros(1, T, dtype=torch.bool)
        mask[0, start:end] = True
        pj, pr = self.model(torch.from_numpy(j)[None], torch.from_numpy(r)[None], mask)
        pj, pr = pj[0].numpy().astype(np.float64), pr[0].numpy().astype(np.float64)  # (4*J_rot, T), (7, T)
        q = quat.copy()
        pq = pj.T.reshape(T, len(self.rot), 4)
        q[start:end, self.rot] = pq[start:end]
        rq = pr[:4].T[start:end]
        q[start:end, 0] = rq / np.linalg.norm(rq, axis=1, keepdims=True)
        p = root_mm.copy()
        vel = pr[4:6].T * VELOCITY_MM  # (T, 2) [mm/frame]
        xy = p[start - 1, :2] + np.cumsum(vel[start:end], axis=0)
        # the integrated path lands where the known frame after the mask is: spread the miss over the masked frames
        miss = p[end, :2] - (xy[-1] + vel[end] if end < T else xy[-1])
        xy += miss * ((np.arange(1, end - start + 1)) / (end - start + 1))[:, None]
        p[start:end, :2] = xy
        p[start:end, 2] = pr[6, start:end] * HEIGHT_MM
        return q, p


def _batches(n: int, size: int, rng: np.random.Generator):
    idx = rng.permutation(n)
    for a in range(0, n, size):
        yield idx[a : a + size]


def _loss(
    model: InpaintModel, j: torch.Tensor, r: torch.Tensor, mask: torch.Tensor, context_weight: float
) -> tuple[torch.Tensor, float, float]:
    pj, pr = model(j, r, mask)
    w = torch.where(
        mask, 1.0, context_weight
    )  # (B, T): the filled frames count fully, the context it only reproduces less
    w = w / w.mean()
    lj = geodesic_loss(pj, j, w)
    lr = ((pr - r).abs().sum(dim=1) * w).mean()
    return lj + lr, float(lj.detach()), float(lr.detach())


def train_windows(
    train: Windows, valid: Windows, cfg: InpaintConfig, tcfg: InpaintTrainConfig, log=None
) -> tuple[InpaintModel, list[dict], float]:
    """Train on ``train``, schedule on ``valid``; returns the model with the best validation loss, the history and
    seconds."""
    if len(train.source) == 0:
        raise MotionError(
            f"no training window of {cfg.window_frames} solved frames; use shorter windows or more recordings"
        )
    torch.manual_seed(tcfg.seed)
    rng = np.random.default_rng(tcfg.seed)
    n_rot = train.joints.shape[1] // 4
    model = InpaintModel(n_rot, cfg)
    opt = torch.optim.Adam(model.parameters(), lr=tcfg.lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, patience=tcfg.plateau_patience, factor=tcfg.plateau_factor)
    T = cfg.window_frames
    mask1 = torch.zeros(T, dtype=torch.bool)
    mask1[cfg.mask_start : cfg.mask_start + cfg.mask_frames] = True
    tj, tr = torch.from_numpy(train.joints), torch.from_numpy(train.root)
    vj, vr = torch.from_numpy(valid.joints), torch.from_numpy(valid.root)
    history: list[dict] = []
    best, best_state = float("inf"), None
    t0 = time.perf_counter()

    def validation_loss() -> float:
        with torch.no_grad():
            parts = [
                (len(b), float(_loss(model, vj[b], vr[b], mask1.expand(len(b), T), tcfg.context_weight)[0]))
                for b in _batches(len(valid.source), 256, rng)
            ]
        return sum(k * v for k, v in parts) / sum(k for k, _ in parts)

    if len(valid.source):
        # epoch 0, the untrained model: it returns its input's fill (with masked_input='blend', the blending baseline)
        model.eval()
        best = validation_loss()
        best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        history.append(
            {"epoch": 0, "train_loss": None, "valid_loss": best, "lr": tcfg.lr, "s": time.perf_counter() - t0}
        )
        if log:
            log(f"epoch 0 (untrained): valid {best:.4f}")
    for epoch in range(1, tcfg.epochs + 1):
        model.train()
        tot, n = 0.0, 0
        for b in _batches(len(train.source), tcfg.batch_size, rng):
            loss, _, _ = _loss(model, tj[b], tr[b], mask1.expand(len(b), T), tcfg.context_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot, n = tot + float(loss.detach()) * len(b), n + len(b)
        model.eval()
        vl = validation_loss() if len(valid.source) else tot / n
        sched.step(vl)
        history.append(
            {
                "epoch": epoch,
                "train_loss": tot / n,
                "valid_loss": vl,
                "lr": opt.param_groups[0]["lr"],
                "s": time.perf_counter() - t0,
            }
        )
        if log:
            log(
                f"epoch {epoch}: train {tot / n:.4f}, valid {vl:.4f}, lr {opt.param_groups[0]['lr']:.2e}, "
                f"{time.perf_counter() - t0:.0f} s"
            )
        if vl < best:
            best, best_state = vl, {k: v.detach().clone() for k, v in model.state_dict().items()}
    model.load_state_dict(best_state)
    return model.eval(), history, time.perf_counter() - t0


def train_inpainting(
    ds, cfg: InpaintConfig = InpaintConfig(), tcfg: InpaintTrainConfig = InpaintTrainConfig(), log=None
) -> InpaintRun:
    """Train on the dataset's solved recordings, holding out ``tcfg.n_test_files`` of them."""
    recs, joints, parents, fps, skipped = recordings(ds, log=log)
    for s in skipped:
        if log:
            log(f"skipped {s}")
    train_ids, test_ids = split_files([r.c3d_id for r in recs], tcfg.n_test_files, tcfg.seed)
    valid_ids: list[str] = []
    if tcfg.n_valid_files and len(train_ids) > 2 * tcfg.n_valid_files:
        train_ids, valid_ids = split_files(train_ids, tcfg.n_valid_files, tcfg.seed + 1)
    w = cut_windows([r for r in recs if r.c3d_id in train_ids], parents, cfg.window_frames, tcfg.stride_frames)
    n = len(w.source)
    keep = np.arange(n)
    if tcfg.max_train_windows is not None and n > tcfg.max_train_windows:
        keep = np.sort(np.random.default_rng(tcfg.seed).choice(n, tcfg.max_train_windows, replace=False))
    if valid_ids:
        tr_idx = keep
        valid = cut_windows([r for r in recs if r.c3d_id in valid_ids], parents, cfg.window_frames, tcfg.stride_frames)
    else:
        is_valid = (np.arange(n) // 4) % tcfg.valid_every == tcfg.valid_every - 1  # blocks of 4 neighbouring windows
        tr_idx = keep[~is_valid[keep]]
        va_idx = np.flatnonzero(is_valid)
        valid = Windows(w.joints[va_idx], w.root[va_idx], [w.source[i] for i in va_idx])
    train = Windows(w.joints[tr_idx], w.root[tr_idx], [w.source[i] for i in tr_idx])
    if log:
        log(
            f"{len(train.source)} training windows from {len(train_ids)} recordings, {len(valid.source)} validation "
            + (f"windows from {valid_ids}" if valid_ids else "windows among them")
            + f"; held out {test_ids}"
        )
    model, history, secs = train_windows(train, valid, cfg, tcfg, log)
    return InpaintRun(
        model=model,
        config=cfg,
        train_config=tcfg,
        joints=joints,
        parents=parents,
        fps=fps,
        train_files=train_ids,
        valid_files=valid_ids,
        test_files=test_ids,
        history=history,
        train_s=secs,
        n_windows={"train": len(train.source), "valid": len(valid.source)},
        dataset_revision=ds.manifest().revision,
    )


def save_motion_run(run: InpaintRun, out: Path) -> None:
    """``run.json`` and ``weights.safetensors`` (data only: a shared run cannot execute code on loading)."""
    meta = {
        "format": RUN_FORMAT,
        "kind": "inpainting",
        "config": asdict(run.config),
        "train_config": asdict(run.train_config),
        "joints": list(run.joints),
        "parents": list(run.parents),
        "fps": run.fps,
        "train_files": run.train_files,
        "valid_files": run.valid_files,
        "test_files": run.test_files,
        "history": run.history,
        "train_s": run.train_s,
        "n_windows": run.n_windows,
        "dataset_revision": run.dataset_revision,
        "n_rot_joints": run.model.n_rot_joints,
    }
    write_run(out, meta, run.model.state_dict())


def load_motion_run(path: Path) -> InpaintRun:
    """Read a run written by :func:`save_motion_run`; raises MotionError naming the file when it is not one."""
    d = Path(path)
    meta, weights = read_run(
        d, RUN_FORMAT, "a motion run", "train a motion run with 'choreo motion train'", "a CAU run goes to --cau"
    )
    try:
        cfg = InpaintConfig(**meta["config"])
        tcfg = InpaintTrainConfig(**meta["train_config"])
        model = InpaintModel(int(meta["n_rot_joints"]), cfg)
        model.load_state_dict(weights())
    except (KeyError, TypeError, ValueError, RuntimeError, OSError) as exc:
        raise MotionError(f"{d}: the run's config or weights do not load ({type(exc).__name__}: {exc})") from None
    return InpaintRun(
        model=model.eval(),
        config=cfg,
        train_config=tcfg,
        joints=tuple(meta["joints"]),
        parents=tuple(meta["parents"]),
        fps=float(meta["fps"]),
        train_files=meta["train_files"],
        valid_files=meta.get("valid_files", []),
        test_files=meta["test_files"],
        history=meta["history"],
        train_s=float(meta["train_s"]),
        n_windows=meta["n_windows"],
        dataset_revision=meta.get("dataset_revision"),
    )


def transition_scores(
    recs: list[Recording],
    parents: tuple[int, ...],
    models: dict[str, Transition],
    window_frames: int = 192,
    mask_frames: int = 64,
    stride_frames: int = 96,
) -> dict[str, dict]:
    """Geodesic distance per frame [rad] of each model's filled middle ``mask_frames`` against the recordings' own
    frames.

    Each model fills the same windows (``window_frames`` solved frames every
    ``stride_frames``); a blending model reads only the frames next to the mask.
    Also returns the inpainting time per window [ms].
    """
    rot = rotating_joints(parents)
    start = (window_frames - mask_frames) // 2
    mask = np.zeros(window_frames, dtype=bool)
    mask[start : start + mask_frames] = True
    out: dict[str, dict] = {}
    for name, model in models.items():
        dists, secs, n = [], 0.0, 0
        for r in recs:
            ok = np.concatenate([[0], np.cumsum(~r.solved)])
            for a in range(0, r.local_quat.shape[0] - window_frames + 1, stride_frames):
                if ok[a + window_frames] - ok[a]:
                    continue
                q, p = r.local_quat[a : a + window_frames], r.root_position_mm[a : a + window_frames]
                t = time.perf_counter()
                fq, _ = model.fill(q, p, start, start + mask_frames)
                secs += time.perf_counter() - t
                n += 1
                dists.append(geodesic_per_frame(fq, q, mask, np.isin(np.arange(q.shape[1]), rot)))
        out[name] = {
            "geodesic_rad": float(np.mean(dists)) if dists else float("nan"),
            "n_windows": n,
            "ms_per_window": 1000 * secs / max(n, 1),
        }
    return out


def blend_model(mask_frames: int) -> LinearBlend:
    return LinearBlend(BlendConfig(mask_frames))
