"""Training CAU prediction models on a dataset, and the runs they leave behind.

A run directory holds ``run.json`` (config, vocabulary, split, tempo ranges,
the dataset's manifest checksum; the n-gram's counts), ``weights.safetensors``
(neural models), ``history.json`` and ``loss.html`` (the loss curve): data only,
never a pickle. Neural models train on the negative
log-likelihood of the expert sequences with teacher forcing, RMSprop at 1e-3
and ReduceLROnPlateau (patience 8, factor 0.9) on the validation loss, as the
paper says; the weights of the best validation epoch are kept, and training
stops after ``patience`` epochs without improvement.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from tqdm import tqdm

from baselines.cau.choreonet import ModelConfig, build
from baselines.cau.data import DanceExample, Split, Vocabulary, build_vocabulary, dance_examples, sod, split_tracks
from baselines.cau.ngram import NgramConfig, NgramModel
from dataset.music.pipeline import tempo_ranges
from dataset.store import Dataset, DatasetError

NEURAL = ("choreonet", "nonrecurrent", "onetoone")
MODEL_NAMES = NEURAL + ("ngram",)


@dataclass
class TrainConfig:
    model: str = "choreonet"
    epochs: int = 300
    patience: int = 30  # epochs without a better validation loss before stopping
    batch_dances: int = 8
    lr: float = 1e-3
    lr_patience: int = 8
    lr_factor: float = 0.9
    seed: int = 0
    n_test: int = 5
    n_folds: int | None = None
    fold: int | None = None
    threads: int = 2


@dataclass
class Run:
    model: object
    model_config: ModelConfig | NgramConfig
    train_config: TrainConfig
    vocab: Vocabulary
    split: Split
    tempo: dict[str, tuple[float, float]]
    manifest_checksum: str
    history: list[dict] = field(default_factory=list)
    best_epoch: int = 0
    train_s: float = 0.0


def _batches(examples: list[DanceExample], vocab: Vocabulary, size: int, rng: np.random.Generator | None):
    order = np.arange(len(examples)) if rng is None else rng.permutation(len(examples))
    idx = vocab.index
    for i in range(0, len(order), size):
        chunk = [examples[j] for j in order[i:i + size]]
        T = max(len(e.tokens) for e in chunk)
        w = np.zeros((len(chunk), T, *chunk[0].windows.shape[1:]), dtype=np.float32)
        prev = np.zeros((len(chunk), T), dtype=np.int64)
        tgt = np.zeros((len(chunk), T), dtype=np.int64)  # 0 = PAD, ignored by the loss
        for b, e in enumerate(chunk):
            n = len(e.tokens)
            w[b, :n] = e.windows
            ids = [idx[t] for t in e.tokens]
            tgt[b, :n] = ids
            prev[b, :n] = [idx[sod(e.dance_type)]] + ids[:-1]
        yield torch.from_numpy(w), torch.from_numpy(prev), torch.from_numpy(tgt)


def _loss(model, examples, vocab, size) -> float:
    model.eval()
    total, n = 0.0, 0
    with torch.no_grad():
        for w, prev, tgt in _batches(examples, vocab, size, None):
            logits = model(w, prev)
            total += float(F.cross_entropy(logits.reshape(-1, logits.shape[-1]), tgt.reshape(-1), ignore_index=0, reduction="sum"))
            n += int((tgt > 0).sum())
    return total / max(n, 1)


def train(ds: Dataset, cfg: TrainConfig, show_progress: bool = False) -> tuple[Run, list[DanceExample]]:
    """Train one model on the dataset's current dances; returns the run and the held-out examples."""
    if cfg.model not in MODEL_NAMES:
        raise DatasetError(f"unknown model {cfg.model!r}; choose one of {', '.join(MODEL_NAMES)}")
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    vocab = build_vocabulary(ds)
    examples, _, skipped = dance_examples(ds, vocab, with_windows=cfg.model in NEURAL)
    try:
        split = split_tracks([e.track_id for e in examples], cfg.seed, cfg.n_test, cfg.n_folds, cfg.fold)
    except ValueError as exc:
        raise DatasetError(f"{ds.root}: {exc}") from None
    split.notes = skipped
    part = {k: [e for e in examples if e.track_id in set(getattr(split, k))] for k in ("train", "valid", "test")}
    split.dance_types = sorted({e.dance_type for e in part["train"]})
    ranges = {k: (v.min_bpm, v.max_bpm) for k, v in tempo_ranges(ds).items()}
    run_args = dict(vocab=vocab, split=split, tempo=ranges, manifest_checksum=ds.manifest().checksum, train_config=cfg)

    if cfg.model == "ngram":
        ncfg = NgramConfig()
        model = NgramModel(ncfg, vocab.tokens).fit([(e.dance_type, e.tokens) for e in part["train"]])
        allowed = vocab.allowed
        hist = [{"epoch": 1, "train_loss": model.nll([(e.dance_type, e.tokens) for e in part["train"]], allowed),
                 "valid_loss": model.nll([(e.dance_type, e.tokens) for e in part["valid"]], allowed) if part["valid"] else None, "lr": None}]
        return Run(model, ncfg, history=hist, best_epoch=1, train_s=time.perf_counter() - t0, **run_args), part["test"]

    mcfg = ModelConfig(model=cfg.model, vocab_size=len(vocab))
    model = build(mcfg)
    opt = torch.optim.RMSprop(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, mode="min", patience=cfg.lr_patience, factor=cfg.lr_factor)
    rng = np.random.default_rng(cfg.seed)
    valid = part["valid"] or part["train"]  # tiny datasets: no separate validation tracks
    best, best_state, best_epoch, history = float("inf"), None, 0, []
    bar = tqdm(range(1, cfg.epochs + 1), desc=f"train {cfg.model}", unit="epoch", disable=not show_progress)
    for epoch in bar:
        model.train()
        total, n = 0.0, 0
        for w, prev, tgt in _batches(part["train"], vocab, cfg.batch_dances, rng):
            logits = model(w, prev)  # (B, T, V)
            loss = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), tgt.reshape(-1), ignore_index=0)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            opt.step()
            k = int((tgt > 0).sum())
            total, n = total + loss.item() * k, n + k
        vloss = _loss(model, valid, vocab, cfg.batch_dances)
        sched.step(vloss)
        history.append({"epoch": epoch, "train_loss": total / max(n, 1), "valid_loss": vloss, "lr": opt.param_groups[0]["lr"]})
        if vloss < best - 1e-6:
            best, best_epoch = vloss, epoch
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        bar.set_postfix(train=f"{total / max(n, 1):.3f}", valid=f"{vloss:.3f}", best=best_epoch)
        if epoch - best_epoch >= cfg.patience:
            break
    model.load_state_dict(best_state)
    model.eval()
    return Run(model, mcfg, history=history, best_epoch=best_epoch, train_s=time.perf_counter() - t0, **run_args), part["test"]


RUN_FILE, WEIGHTS_FILE = "run.json", "weights.safetensors"
RUN_FORMAT = 2


def save_run(run: Run, out: Path) -> None:
    """Write the run as data only: ``run.json`` (config, vocabulary, split, n-gram counts) and ``weights.safetensors``.

    Runs are shared between people, so nothing in them may execute on loading: no pickle anywhere.
    """
    out.mkdir(parents=True, exist_ok=True)
    is_ngram = isinstance(run.model, NgramModel)
    meta = {
        "format": RUN_FORMAT, "kind": "ngram" if is_ngram else run.model_config.model, "model_config": asdict(run.model_config),
        "train_config": asdict(run.train_config), "vocab": run.vocab.to_json(), "split": asdict(run.split), "tempo": run.tempo,
        "manifest_checksum": run.manifest_checksum, "best_epoch": run.best_epoch, "train_s": run.train_s,
        "ngram_counts": run.model.state() if is_ngram else None,
    }
    if not is_ngram:
        save_file({k: v.detach().contiguous() for k, v in run.model.state_dict().items()}, str(out / WEIGHTS_FILE))
    (out / RUN_FILE).write_text(json.dumps(meta, indent=1))
    (out / "history.json").write_text(json.dumps(run.history, indent=1))
    _loss_curve(run).write_html(out / "loss.html", include_plotlyjs=True)


def _loss_curve(run: Run):
    import plotly.graph_objects as go

    ep = [h["epoch"] for h in run.history]
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=ep, y=[h["train_loss"] for h in run.history], name="train"))
    fig.add_trace(go.Scatter(x=ep, y=[h["valid_loss"] for h in run.history], name="validation"))
    fig.add_vline(x=run.best_epoch, line_dash="dot", annotation_text=f"best epoch {run.best_epoch}")
    fig.update_layout(title=f"{run.train_config.model}: negative log-likelihood per token", xaxis_title="epoch", yaxis_title="NLL [nats]")
    return fig


def load_run(path: Path) -> Run:
    """Read a run written by :func:`save_run`; only JSON and safetensors are read, so a shared run cannot run code."""
    d = Path(path)
    if d.is_file():
        d = d.parent
    meta_p = d / RUN_FILE
    if not meta_p.is_file():
        if (d / "model.pt").exists():
            raise DatasetError(f"{d / 'model.pt'}: pickle checkpoints are not loaded (a pickle can run code); "
                               f"retrain with 'choreo train cau' to get {RUN_FILE} and {WEIGHTS_FILE}")
        raise DatasetError(f"{d}: no {RUN_FILE}; train a run with 'choreo train cau'")
    try:
        ck = json.loads(meta_p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{meta_p}: not a readable run file ({exc})") from None
    if not isinstance(ck, dict) or ck.get("format") != RUN_FORMAT:
        raise DatasetError(f"{meta_p}: not a run of this toolkit (format {ck.get('format') if isinstance(ck, dict) else None!r}, expected {RUN_FORMAT})")
    try:
        vocab = Vocabulary.from_json(ck["vocab"])
        tc = TrainConfig(**ck["train_config"])
        split = Split(**ck["split"])
        if ck["kind"] == "ngram":
            cfg = NgramConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in ck["model_config"].items()})
            model = NgramModel.from_state(cfg, vocab.tokens, ck["ngram_counts"])
        else:
            cfg = ModelConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in ck["model_config"].items()})
            model = build(cfg)
            model.load_state_dict(load_file(str(d / WEIGHTS_FILE)))
            model.eval()
        tempo = {k: tuple(v) for k, v in ck["tempo"].items()}
    except FileNotFoundError:
        raise DatasetError(f"{d / WEIGHTS_FILE}: missing; the run is incomplete") from None
    except (KeyError, TypeError, ValueError, RuntimeError, SafetensorError) as exc:
        raise DatasetError(f"{d}: run files do not match this toolkit's models ({type(exc).__name__}: {exc})") from None
    return Run(model, cfg, tc, vocab, split, tempo, ck["manifest_checksum"], [], ck["best_epoch"], ck["train_s"])
