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
from choreo.baselines.motion.inpainting import (
    FILLS,
    ROOT_PARAMS,
    InpaintConfig,
    InpaintModel,
    cubic_fill,
    geodesic_loss,
)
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
    # span lengths drawn for each batch, centred in the window (empty: the model's mask_frames only); the real-junction
    # study scores 16, 32 and 64 frames, so one run fills all three
    mask_choices: tuple[int, ...] = ()
    time_reversed: bool = False  # also train on every window played backwards (twice the windows; a fill has no arrow)
    # which recordings are held out for evaluation: 'junctions' draws them among those holding real junctions
    # (consecutive clips of one take, :mod:`choreo.baselines.motion.junctions`), one per dance type where it can;
    # 'any' among all recordings (the earlier rule)
    heldout_rule: str = "any"
    max_train_s: float | None = None  # stop after the epoch that passes this wall time [s]; resume continues it

    def __post_init__(self) -> None:
        object.__setattr__(self, "mask_choices", tuple(int(m) for m in self.mask_choices))
        if self.heldout_rule not in ("any", "junctions"):
            raise ValueError(f"heldout_rule is 'any' or 'junctions', got {self.heldout_rule!r}")
        if self.epochs < 0 or self.batch_size < 1:
            raise ValueError(f"epochs >= 0 and batch_size >= 1, got {self.epochs}, {self.batch_size}")


@dataclass(frozen=True)
class Recording:
    c3d_id: str
    local_quat: np.ndarray  # (n, J, 4)
    root_position_mm: np.ndarray  # (n, 3) [mm]
    solved: np.ndarray  # (n,) bool: every rotating joint and the root solved
    offsets_mm: np.ndarray | None = None  # (J, 3) the subject's rest offsets [mm], for forward kinematics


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
        out.append(Recording(cid, q, root, solved, np.nan_to_num(m.offsets_mm)))
        if log:
            log(f"{cid}: {m.n_frames} frames, {solved.mean():.0%} solved")
    if layout is None:
        raise MotionError(
            f"{ds.root}: no C3D file could be solved into a skeleton" + (f" ({skipped[0]})" if skipped else "")
        )
    return out, layout[0], layout[1], float(fps), skipped


def cut_windows(
    recs: list[Recording], parents: tuple[int, ...], window_frames: int, stride_frames: int, time_reversed: bool = False
) -> Windows:
    """Windows of ``window_frames`` solved frames every ``stride_frames``; with ``time_reversed`` each also backwards
    (its source's first frame then reads ``-1 - a``)."""
    rot = rotating_joints(parents)
    J, R, src = [], [], []
    for r in recs:
        ok = np.concatenate([[0], np.cumsum(~r.solved)])  # unsolved frames before each index
        for a in range(0, r.local_quat.shape[0] - window_frames + 1, stride_frames):
            if ok[a + window_frames] - ok[a]:
                continue
            q, p = r.local_quat[a : a + window_frames], r.root_position_mm[a : a + window_frames]
            for back in (False, True) if time_reversed else (False,):
                j, rt = frame_params(q[::-1] if back else q, p[::-1] if back else p, rot)
                J.append(j)
                R.append(rt)
                src.append((r.c3d_id, -1 - a if back else a))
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

    def transition(self, mask_frames: int | None = None) -> "InpaintTransition":
        return InpaintTransition(self.model, self.config, self.parents, mask_frames)


class InpaintTransition:
    """A trained model as a :class:`~choreo.baselines.motion.blending.Transition`; with ``model=None`` the fill it
    starts from (``cfg.masked_input``: the cubic curve by default) and nothing added.

    It fills any span ``[start, end)`` of a ``window_frames`` window with a known frame either side; a run trained
    on one span length (``mask_choices`` empty) has seen only that one.
    """

    def __init__(
        self, model: InpaintModel | None, cfg: InpaintConfig, parents: tuple[int, ...], mask_frames: int | None = None
    ):
        self.model, self.cfg, self.parents = (model.eval() if model is not None else None), cfg, parents
        # the span apply_transitions gives it (any span fits a window; this is the one a dance's junctions get)
        self.context_frames, self.mask_frames = cfg.window_frames, int(mask_frames or cfg.mask_frames)
        self.rot = rotating_joints(parents)

    @torch.no_grad()
    def fill(self, quat: np.ndarray, root_mm: np.ndarray, start: int, end: int) -> tuple[np.ndarray, np.ndarray]:
        T = self.cfg.window_frames
        if quat.shape[0] != T or not 0 < start < end < T:
            raise ValueError(
                f"the model fills a span with a known frame either side in a window of {T} frames, "
                f"not [{start}, {end}) "
                f"of {quat.shape[0]}"
            )
        j, r = frame_params(quat, root_mm, self.rot)
        mask = torch.zeros(1, T, dtype=torch.bool)
        mask[0, start:end] = True
        tj, tr = torch.from_numpy(j)[None], torch.from_numpy(r)[None]
        if self.model is None:
            fill = FILLS.get(self.cfg.masked_input, cubic_fill)
            pj, pr = fill(tj, mask), fill(tr, mask)
        else:
            pj, pr = self.model(tj, tr, mask)
        pj, pr = pj[0].numpy().astype(np.float64), pr[0].numpy().astype(np.float64)  # (4*J_rot, T), (7, T)
        q = quat.copy()
        pq = pj.T.reshape(T, len(self.rot), 4)
        q[start:end, self.rot] = pq[start:end] / np.linalg.norm(pq[start:end], axis=-1, keepdims=True)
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


def _masks(cfg: InpaintConfig, tcfg: InpaintTrainConfig) -> tuple[int, ...]:
    """Span lengths trained and validated [frames]."""
    ms = tcfg.mask_choices or (cfg.mask_frames,)
    for m in ms:
        if not 0 < m < cfg.window_frames - 1:
            raise MotionError(f"a span of {m} frames does not leave known frames on both sides of {cfg.window_frames}")
    return ms


def centred_mask(window_frames: int, mask_frames: int, batch: int, device: str = "cpu") -> torch.Tensor:
    """(batch, T) bool: the middle ``mask_frames`` of each window (first frame ``(T - m) // 2``)."""
    m = torch.zeros(window_frames, dtype=torch.bool, device=device)
    a = (window_frames - mask_frames) // 2
    m[a : a + mask_frames] = True
    return m.expand(batch, window_frames)


@dataclass
class TrainState:
    """Where a training stands after an epoch: enough to continue it exactly (``checkpoint`` / ``resume``).

    ``meta`` is JSON (epoch, history, best loss, schedule, optimiser groups, the numpy generator);
    ``tensors`` holds the model, the best epoch's model, the optimiser's moments and torch's generator.
    """

    meta: dict
    tensors: dict[str, torch.Tensor]


def _capture(model, best_state, opt, sched, rng, epoch, history, best) -> TrainState:
    tensors = {f"model/{k}": v.detach().cpu().clone() for k, v in model.state_dict().items()}
    tensors.update({f"best/{k}": v.detach().cpu().clone() for k, v in best_state.items()})
    osd = opt.state_dict()
    for i, st in osd["state"].items():
        for k, v in st.items():
            tensors[f"opt/{i}/{k}"] = (v if torch.is_tensor(v) else torch.tensor(v)).detach().cpu().clone()
    tensors["torch_rng"] = torch.get_rng_state()
    groups = [{k: (list(v) if isinstance(v, tuple) else v) for k, v in g.items()} for g in osd["param_groups"]]
    meta = {
        "epoch": epoch,
        "history": history,
        "best": best,
        "sched": sched.state_dict(),
        "opt_groups": groups,
        "numpy_rng": rng.bit_generator.state,
    }
    return TrainState(meta, tensors)


def _restore(state: TrainState, model, opt, sched, rng, device: str) -> tuple[dict, int, list[dict], float]:
    t = state.tensors
    model.load_state_dict({k[6:]: v for k, v in t.items() if k.startswith("model/")})
    best_state = {k[5:]: v.to(device) for k, v in t.items() if k.startswith("best/")}
    per: dict[int, dict] = {}
    for k, v in t.items():
        if k.startswith("opt/"):
            _, i, name = k.split("/", 2)
            per.setdefault(int(i), {})[name] = v.to(device) if name != "step" else v
    groups = [{k: (tuple(v) if k == "betas" else v) for k, v in g.items()} for g in state.meta["opt_groups"]]
    opt.load_state_dict({"state": per, "param_groups": groups})
    sched.load_state_dict(state.meta["sched"])
    rng.bit_generator.state = state.meta["numpy_rng"]
    torch.set_rng_state(t["torch_rng"])
    return best_state, int(state.meta["epoch"]), list(state.meta["history"]), float(state.meta["best"])


def train_windows(
    train: Windows,
    valid: Windows,
    cfg: InpaintConfig,
    tcfg: InpaintTrainConfig,
    log=None,
    *,
    device: str = "cpu",
    checkpoint=None,
    resume: TrainState | None = None,
) -> tuple[InpaintModel, list[dict], float]:
    """Train on ``train``, schedule on ``valid``; returns the model with the best validation loss, the history and
    seconds.

    Each batch fills spans of one length drawn from ``tcfg.mask_choices``; the validation loss is the mean over
    those lengths. ``checkpoint(state)`` (a :class:`TrainState`) is called after every epoch; ``resume`` continues
    from such a state (same data and configs), so a run stopped by ``tcfg.max_train_s`` or by the user goes on
    where it was. ``device``: a torch device ('cpu', 'cuda').
    """
    if len(train.source) == 0:
        raise MotionError(
            f"no training window of {cfg.window_frames} solved frames; use shorter windows or more recordings"
        )
    torch.manual_seed(tcfg.seed)
    rng = np.random.default_rng(tcfg.seed)
    n_rot = train.joints.shape[1] // 4
    model = InpaintModel(n_rot, cfg).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=tcfg.lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, patience=tcfg.plateau_patience, factor=tcfg.plateau_factor)
    T = cfg.window_frames
    masks = _masks(cfg, tcfg)
    tj, tr = torch.from_numpy(train.joints), torch.from_numpy(train.root)
    vj, vr = torch.from_numpy(valid.joints), torch.from_numpy(valid.root)
    history: list[dict] = []
    best, best_state = float("inf"), None
    t0 = time.perf_counter()
    spent = 0.0  # seconds of earlier sessions of a resumed run

    def validation_loss() -> tuple[float, dict[str, float]]:
        per: dict[str, float] = {}
        with torch.no_grad():
            for m in masks:
                parts = []
                for a in range(0, len(valid.source), 256):
                    b = slice(a, a + 256)
                    j, r = vj[b].to(device), vr[b].to(device)
                    parts.append(
                        (len(j), float(_loss(model, j, r, centred_mask(T, m, len(j), device), tcfg.context_weight)[0]))
                    )
                per[str(m)] = sum(k * v for k, v in parts) / sum(k for k, _ in parts)
        return float(np.mean(list(per.values()))), per

    first = 1
    if resume is not None:
        best_state, done, history, best = _restore(resume, model, opt, sched, rng, device)
        first, spent = done + 1, float(history[-1]["s"]) if history else 0.0
        if log:
            log(f"resumed after epoch {done} (best validation loss {best:.4f})")
    elif len(valid.source):
        # epoch 0, the untrained model: it returns its input's fill (with masked_input='blend', the blending baseline)
        model.eval()
        best, per = validation_loss()
        best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        history.append(
            {"epoch": 0, "train_loss": None, "valid_loss": best, "valid_by_frames": per, "lr": tcfg.lr, "s": 0.0}
        )
        if log:
            log(f"epoch 0 (untrained: the fill): valid {best:.4f} " + " ".join(f"{k}:{v:.4f}" for k, v in per.items()))
    for epoch in range(first, tcfg.epochs + 1):
        model.train()
        tot, n = 0.0, 0
        for b in _batches(len(train.source), tcfg.batch_size, rng):
            m = int(masks[rng.integers(len(masks))])
            j, r = tj[b].to(device), tr[b].to(device)
            loss, _, _ = _loss(model, j, r, centred_mask(T, m, len(b), device), tcfg.context_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot, n = tot + float(loss.detach()) * len(b), n + len(b)
        model.eval()
        vl, per = validation_loss() if len(valid.source) else (tot / n, {})
        sched.step(vl)
        secs = spent + time.perf_counter() - t0
        history.append(
            {
                "epoch": epoch,
                "train_loss": tot / n,
                "valid_loss": vl,
                "valid_by_frames": per,
                "lr": opt.param_groups[0]["lr"],
                "s": secs,
            }
        )
        if vl < best or best_state is None:
            best, best_state = vl, {k: v.detach().clone() for k, v in model.state_dict().items()}
        if log:
            log(
                f"epoch {epoch}/{tcfg.epochs}: train {tot / n:.4f}, valid {vl:.4f} ("
                + " ".join(f"{k}:{v:.4f}" for k, v in per.items())
                + f"), best {best:.4f}, lr {opt.param_groups[0]['lr']:.2e}, {secs:.0f} s"
            )
        if checkpoint is not None:
            checkpoint(_capture(model, best_state, opt, sched, rng, epoch, history, best))
        if tcfg.max_train_s is not None and time.perf_counter() - t0 >= tcfg.max_train_s and epoch < tcfg.epochs:
            if log:
                log(f"stopped after epoch {epoch}: the budget of {tcfg.max_train_s:.0f} s is spent; resume to go on")
            break
    if best_state is None:
        best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    model.load_state_dict(best_state)
    return model.cpu().eval(), history, spent + time.perf_counter() - t0


def heldout_split(ds, ids: list[str], tcfg: InpaintTrainConfig) -> tuple[list[str], list[str]]:
    """(train, test) recordings by ``tcfg.heldout_rule`` (see :class:`InpaintTrainConfig`)."""
    if tcfg.heldout_rule == "any":
        return split_files(ids, tcfg.n_test_files, tcfg.seed)
    from choreo.baselines.motion.junctions import dance_types, junction_heldout, junctions_from_clips

    clips = ds.read("clips")
    return junction_heldout(ids, junctions_from_clips(clips), tcfg.n_test_files, tcfg.seed, dance_types(clips))


def train_inpainting(
    ds,
    cfg: InpaintConfig = InpaintConfig(),
    tcfg: InpaintTrainConfig = InpaintTrainConfig(),
    log=None,
    *,
    device: str = "cpu",
    checkpoint=None,
    resume: TrainState | None = None,
) -> InpaintRun:
    """Train on the dataset's solved recordings, holding out ``tcfg.n_test_files`` of them (``device``,
    ``checkpoint``, ``resume``: as :func:`train_windows`)."""
    recs, joints, parents, fps, skipped = recordings(ds, log=log)
    for s in skipped:
        if log:
            log(f"skipped {s}")
    train_ids, test_ids = heldout_split(ds, [r.c3d_id for r in recs], tcfg)
    valid_ids: list[str] = []
    if tcfg.n_valid_files and len(train_ids) > 2 * tcfg.n_valid_files:
        train_ids, valid_ids = split_files(train_ids, tcfg.n_valid_files, tcfg.seed + 1)
    w = cut_windows(
        [r for r in recs if r.c3d_id in train_ids], parents, cfg.window_frames, tcfg.stride_frames, tcfg.time_reversed
    )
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
    model, history, secs = train_windows(
        train, valid, cfg, tcfg, log, device=device, checkpoint=checkpoint, resume=resume
    )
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


def checkpoint_writer(out: Path, cfg: InpaintConfig, tcfg: InpaintTrainConfig):
    """A ``checkpoint`` callback for :func:`train_inpainting` that keeps the latest epoch's state in run folder
    ``out`` (``checkpoint.json`` + ``checkpoint.safetensors``) with the configs it belongs to."""
    from choreo.baselines.motion.io import write_checkpoint

    def write(state: TrainState) -> None:
        write_checkpoint(out, {**state.meta, "config": asdict(cfg), "train_config": asdict(tcfg)}, state.tensors)

    return write


def read_train_state(out: Path, cfg: InpaintConfig, tcfg: InpaintTrainConfig) -> TrainState | None:
    """The checkpoint in ``out`` to resume from, or None when there is none; MotionError when it was written with
    another model config or training data (a changed epoch count or time budget is fine: that is how a run goes
    on)."""
    from choreo.baselines.motion.io import read_checkpoint

    got = read_checkpoint(out)
    if got is None:
        return None
    meta, tensors = got
    free = ("epochs", "max_train_s")
    mine = {k: v for k, v in asdict(tcfg).items() if k not in free}
    theirs = {k: v for k, v in meta.get("train_config", {}).items() if k not in free}
    mine["mask_choices"] = list(mine["mask_choices"])
    if meta.get("config") != asdict(cfg) or theirs != mine:
        diff = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k)) + (
            ["model config"] if meta.get("config") != asdict(cfg) else []
        )
        raise MotionError(
            f"{out}: the checkpoint was written with other settings ({', '.join(diff)}); "
            "give the same options to resume, or another -o to start afresh"
        )
    return TrainState(meta, tensors)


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
