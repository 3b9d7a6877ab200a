"""Training CAU prediction models on a dataset, and the runs they leave behind.

A run directory holds ``run.json`` (config, vocabulary, split, tempo ranges,
the dataset's manifest checksum; the n-gram's training sequences),
``weights.safetensors`` (neural models), ``history.json`` and ``loss.html`` (the
loss curve): data only, never a pickle.

Neural models train on the negative log-likelihood of the expert steps with
teacher forcing (plus that of the expert's start beat under the start head),
RMSprop at 1e-3 and ReduceLROnPlateau (patience 8, factor 0.9) on the
validation loss, as the paper says; the weights of the best validation epoch
are kept, and training stops after ``patience`` epochs without improvement.
What the paper leaves open, chosen on validation tracks only:

* every current dance trains the decoder, also those whose music is absent
  (with m_t zero and the music-present flag off); a share of the others is
  shown without music too (``music_dropout``), so the decoder is also a good
  model of the type's grammar alone;
* the music is augmented per dance and epoch: chroma rolled by a random number
  of semitones (a transposed song keeps its choreography) and time stretched
  by a random factor in ``1 ± tempo_jitter`` (the beats move with it);
* half of the sequences are shown with the beats left to the end of their span
  (what a user gives when asking for "a dance from here to here"), half without.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from tqdm import tqdm

from choreo.baselines.cau.choreonet import MAX_BAR, ModelConfig, build, position_features
from choreo.baselines.cau.data import (
    EOD,
    Dance,
    Split,
    TrackMusic,
    Vocabulary,
    build_vocabulary,
    load_corpus,
    sod,
    split_tracks,
)
from choreo.baselines.cau.ngram import NgramConfig, NgramModel
from choreo.dataset.music.pipeline import tempo_ranges
from choreo.dataset.records import DANCE_TYPES
from choreo.dataset.store import Dataset, DatasetError, check_output_path, share_like_open

NEURAL = ("choreonet", "nonrecurrent", "onetoone")
MODEL_NAMES = NEURAL + ("ngram",)
TYPE_INDEX = {t: i for i, t in enumerate(DANCE_TYPES)}


@dataclass
class TrainConfig:
    model: str = "choreonet"
    epochs: int = 100
    patience: int = 12  # epochs without a better validation loss before stopping
    batch_dances: int = 8
    lr: float = 1e-3
    lr_patience: int = 8
    lr_factor: float = 0.9
    seed: int = 0
    n_test: int = 5
    n_folds: int | None = None
    fold: int | None = None
    threads: int = 2
    music_dropout: float = 0.1  # share of dances with music shown without it
    chroma_roll: bool = True
    tempo_jitter: float = 0.1
    span_share: float = 0.5  # share of sequences shown with the beats left to their end
    no_music_dances: bool = True  # dances whose music is absent train the decoder
    start_weight: float = 1.0  # weight of the start and end heads' losses (one decision each per dance)
    lm_weights: tuple[float, ...] = (
        0.0,
        0.5,
        1.0,
    )  # fusion weights tried on the validation tracks (0: the network alone)
    include: tuple[
        str, ...
    ] = ()  # besides approved dances by people: "submitted", "drafts", "model" (see data.training_revisions)


@dataclass(kw_only=True)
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
    lm: NgramModel | None = None  # neural runs: the type's n-gram, fitted on the same training dances
    lm_weight: float = 0.0  # its weight in shallow fusion, chosen on the validation tracks
    selection: list[dict] = field(default_factory=list)  # what the choice of lm_weight saw
    trained_on: list[dict] = field(
        default_factory=list
    )  # every dance and revision of the training and validation sides
    dataset_revision: int | None = None
    dataset_path: str = ""
    scores: dict = field(default_factory=dict)  # held-out scores at training time (span mode), for `choreo runs`

    @property
    def epochs(self) -> int:
        """Epochs trained (per network, rounded, for an ensemble, whose history holds every member's)."""
        members = max(1, len({h.get("member", 0) for h in self.history}))
        return int(round(len(self.history) / members))

    def decoding(self) -> dict:
        """The keyword arguments of :func:`choreo.baselines.cau.generate.generate` this run decodes with."""
        return {"lm": self.lm, "lm_weight": self.lm_weight} if self.lm is not None else {}


@dataclass(kw_only=True)
class Batch:
    feats: torch.Tensor  # (B, 16, N) frame features, zero where absent
    present: torch.Tensor  # (B,) bool: the dance has music (and it is shown)
    times_s: torch.Tensor  # (B, T) time of each step's beat in the (stretched) music [s]
    prev: (
        torch.Tensor
    )  # (B, T, C) ids of the C previous tokens, most recent first (SOD of the type before the first step)
    tgt: torch.Tensor  # (B, T) next token ids (steps, then EOD); 0 = PAD, ignored
    pos: torch.Tensor  # (B, T, N_POS)
    start_times_s: torch.Tensor  # (B, S) times of the first S grid beats [s]
    start_bar: torch.Tensor  # (B, S, MAX_BAR)
    start_valid: torch.Tensor  # (B, S) bool
    start_tgt: torch.Tensor  # (B,) the expert's start beat; -100 = no music or beyond S (ignored)
    types: torch.Tensor  # (B,)
    end_times_s: torch.Tensor  # (B, E) times of the beats 0..E-1 after the start [s]
    end_bar: torch.Tensor  # (B, E, MAX_BAR)
    end_valid: torch.Tensor  # (B, E) bool: a beat of the track, after the start
    end_tgt: torch.Tensor  # (B,) the expert's length in beats; -100 = no music or beyond the candidates (ignored)
    track_end_s: torch.Tensor  # (B,) where the (stretched) music ends [s]; 0 without music


def make_batch(
    dances: list[Dance],
    music: dict[str, TrackMusic],
    vocab: Vocabulary,
    cfg: ModelConfig,
    tc: TrainConfig,
    rng: np.random.Generator | None,
    span_known: bool | None = None,
) -> Batch:
    """Tensors for a batch of dances; ``rng`` given = training (augmentation, music dropout, random span knowledge)."""
    idx = vocab.index
    B, T, S, E, C = (
        len(dances),
        max(len(d.caus) + 1 for d in dances),
        cfg.start_beats,
        cfg.end_beats,
        cfg.context_tokens,
    )
    feats_l, present = [], np.zeros(B, bool)
    times = np.zeros((B, T), np.float32)
    prev = np.zeros((B, T, C), np.int64)
    tgt = np.zeros((B, T), np.int64)
    pos = np.zeros((B, T, position_features(np.zeros(1, int), np.zeros(1, int), None, False).shape[1]), np.float32)
    st_t, st_bar, st_valid = np.zeros((B, S), np.float32), np.zeros((B, S, MAX_BAR), np.float32), np.zeros((B, S), bool)
    st_tgt = np.full(B, -100, np.int64)
    en_t, en_bar, en_valid = np.zeros((B, E), np.float32), np.zeros((B, E, MAX_BAR), np.float32), np.zeros((B, E), bool)
    en_tgt = np.full(B, -100, np.int64)
    track_end = np.zeros(B, np.float32)
    for i, d in enumerate(dances):
        n = len(d.caus) + 1
        ids = [idx[c] for c in d.caus] + [idx[EOD]]
        tgt[i, :n] = ids
        hist = [idx[sod(d.dance_type)]] * C + ids[:-1]  # the SOD pads the context before the first step
        for j in range(C):
            prev[i, :n, j] = hist[C - 1 - j : C - 1 - j + n]
        beats = d.step_beats()  # (n,) grid beats of the steps and EOD
        elapsed = beats - beats[0]
        known = span_known if span_known is not None else (rng is not None and rng.random() < tc.span_share)
        remaining = (d.total_beats - elapsed) if known else None
        m = music.get(d.track_id) if d.has_music else None
        shown = m is not None and not (rng is not None and rng.random() < tc.music_dropout)
        if m is not None:
            f, stretch = m.features, 1.0
            if rng is not None:
                if tc.chroma_roll:
                    f = f.copy()
                    f[:12] = np.roll(f[:12], int(rng.integers(12)), axis=0)
                stretch = float(rng.uniform(1 - tc.tempo_jitter, 1 + tc.tempo_jitter)) if tc.tempo_jitter else 1.0
            feats_l.append((f, stretch))
            track_end[i] = m.duration_s * stretch
            times[i, :n] = m.beat_times(beats) * stretch
            bar = np.array([m.bar_position(int(b)) for b in beats])
            s_n = min(S, len(m.grid_s))
            st_t[i, :s_n] = m.grid_s[:s_n] * stretch
            st_valid[i, :s_n] = True
            st_bar[i, np.arange(s_n), [min(m.bar_position(b), MAX_BAR - 1) for b in range(s_n)]] = 1.0
            if d.start_beat is not None and d.start_beat < s_n:
                st_tgt[i] = d.start_beat
            e_n = max(0, min(E, m.beats_in_music() - beats[0]))  # candidate ends: the music's beats from the start on
            if e_n > 1:
                eb = beats[0] + np.arange(e_n)
                en_t[i, :e_n] = m.beat_times(eb) * stretch
                en_bar[i, np.arange(e_n), [min(m.bar_position(int(b)), MAX_BAR - 1) for b in eb]] = 1.0
                en_valid[i, 1:e_n] = True
                if d.total_beats < e_n:
                    en_tgt[i] = d.total_beats
        else:
            feats_l.append((None, 1.0))
            bar = elapsed % 4
        present[i] = shown
        pos[i, :n] = position_features(bar, elapsed, remaining, shown)
    N = max([int(np.ceil(f.shape[1] * s)) for f, s in feats_l if f is not None] or [1])
    feats = torch.zeros(B, cfg.in_channels, N)
    for i, (f, s) in enumerate(feats_l):
        if f is None:
            continue
        x = torch.from_numpy(f)
        if s != 1.0:
            x = F.interpolate(x[None], size=int(np.ceil(f.shape[1] * s)), mode="linear", align_corners=False)[0]
        feats[i, :, : x.shape[1]] = x
    return Batch(
        feats=feats,
        present=torch.from_numpy(present),
        times_s=torch.from_numpy(times),
        prev=torch.from_numpy(prev),
        tgt=torch.from_numpy(tgt),
        pos=torch.from_numpy(pos),
        start_times_s=torch.from_numpy(st_t),
        start_bar=torch.from_numpy(st_bar),
        start_valid=torch.from_numpy(st_valid),
        start_tgt=torch.from_numpy(st_tgt),
        types=torch.tensor([TYPE_INDEX.get(d.dance_type, 0) for d in dances]),
        end_times_s=torch.from_numpy(en_t),
        end_bar=torch.from_numpy(en_bar),
        end_valid=torch.from_numpy(en_valid),
        end_tgt=torch.from_numpy(en_tgt),
        track_end_s=torch.from_numpy(track_end),
    )


def batch_loss(model, b: Batch, start_weight: float) -> tuple[torch.Tensor, float, int, float, int]:
    """(loss to minimise, summed token NLL, tokens, summed start + end NLL, dances with a start)."""
    enc = model.encoder(b.feats) if model.cfg.use_music and bool(b.present.any()) else None  # (B, D, L)
    m = model.music(enc, b.times_s, b.present)  # (B, T, D)
    logits = model(m, b.prev, b.pos)  # (B, T, V)
    tok = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), b.tgt.reshape(-1), ignore_index=0, reduction="sum")
    n_tok = int((b.tgt > 0).sum())
    has_start, has_end = b.start_tgt >= 0, b.end_tgt >= 0
    st_sum, n_st = torch.zeros(()), int(has_start.sum())
    if n_st and enc is not None:
        sl = model.start_logits(
            enc[has_start],
            b.start_times_s[has_start],
            b.start_bar[has_start],
            b.types[has_start],
            b.start_valid[has_start],
        )
        st_sum = st_sum + F.cross_entropy(sl, b.start_tgt[has_start], reduction="sum")
    if int(has_end.sum()) and enc is not None:
        E = b.end_times_s.shape[1]
        el = model.end_logits(
            enc[has_end],
            b.end_times_s[has_end],
            b.end_bar[has_end],
            torch.arange(E).expand(int(has_end.sum()), E),
            b.types[has_end],
            b.end_valid[has_end],
            b.track_end_s[has_end],
        )
        st_sum = st_sum + F.cross_entropy(el, b.end_tgt[has_end], reduction="sum")
    loss = tok / max(n_tok, 1) + start_weight * st_sum / max(n_st, 1)
    return loss, float(tok.detach()), n_tok, float(st_sum.detach()), n_st


def _valid_loss(model, dances, music, vocab, mcfg, tc) -> float:
    """Token NLL per token (the span known, as generation runs) plus start and end NLL per dance."""
    model.eval()
    tok, nt, st, ns = 0.0, 0, 0.0, 0
    with torch.no_grad():
        for i in range(0, len(dances), tc.batch_dances):
            b = make_batch(dances[i : i + tc.batch_dances], music, vocab, mcfg, tc, None, span_known=True)
            _, a, n1, c, n2 = batch_loss(model, b, tc.start_weight)
            tok, nt, st, ns = tok + a, nt + n1, st + c, ns + n2
    return tok / max(nt, 1) + tc.start_weight * st / max(ns, 1)


def kept_split(old: Split, with_music: dict[str, str]) -> Split:
    """``old``'s test and validation tracks that still have dances; every other track trains."""
    test = sorted(set(old.test) & set(with_music))
    valid = sorted(set(old.valid) & set(with_music))
    train = sorted(set(with_music) - set(test) - set(valid))
    if not train:
        raise ValueError(f"no track left to train on besides the held-out {test} and validation {valid} tracks")
    return Split(train, valid, test, old.seed, old.fold, old.n_folds)


def split_corpus(dances: list[Dance], split: Split) -> dict[str, list[Dance]]:
    """Dances of each side; dances without music (tracks in no side) always train."""
    sides = {k: set(getattr(split, k)) for k in ("train", "valid", "test")}
    out = {k: [d for d in dances if d.has_music and d.track_id in v] for k, v in sides.items()}
    out["train"] += [d for d in dances if not d.has_music and d.track_id not in sides["valid"] | sides["test"]]
    return out


def train(
    ds: Dataset,
    cfg: TrainConfig,
    show_progress: bool = False,
    corpus: tuple[list[Dance], dict[str, TrackMusic], list[str]] | None = None,
    model_config: ModelConfig | None = None,
    keep_split: Split | None = None,
) -> tuple[Run, list[Dance]]:
    """Train one model on the dataset's dances (see ``TrainConfig.include``); returns the run and the held-out dances.

    ``keep_split``: hold out that split's test tracks (and validate on its validation tracks) instead of
    drawing a new split, so a retrained run is scored on the same tracks; new tracks train.
    """
    if cfg.model not in MODEL_NAMES:
        raise DatasetError(f"unknown model {cfg.model!r}; choose one of {', '.join(MODEL_NAMES)}")
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    vocab = build_vocabulary(ds)
    dances, music, skipped = corpus if corpus is not None else load_corpus(ds, vocab, include=tuple(cfg.include))
    with_music = {d.track_id: d.dance_type for d in dances if d.has_music}
    if not with_music:
        raise DatasetError(f"{ds.root}: no dance has music features; run 'choreo features {ds.root}' first")
    try:
        split = (
            split_tracks(with_music, cfg.seed, cfg.n_test, cfg.n_folds, cfg.fold)
            if keep_split is None
            else kept_split(keep_split, with_music)
        )
    except ValueError as exc:
        raise DatasetError(f"{ds.root}: {exc}") from None
    split.notes = skipped
    part = split_corpus(dances, split)
    if not cfg.no_music_dances:
        part["train"] = [d for d in part["train"] if d.has_music]
    split.dance_types = sorted({d.dance_type for d in part["train"]})
    ranges = {k: (v.min_bpm, v.max_bpm) for k, v in tempo_ranges(ds).items()}
    man = ds.manifest()
    run_args = dict(
        vocab=vocab,
        split=split,
        tempo=ranges,
        manifest_checksum=man.checksum,
        train_config=cfg,
        trained_on=[d.lineage() for d in part["train"] + part["valid"]],
        dataset_revision=int(man.revision),
        dataset_path=str(Path(ds.root).resolve()),
    )

    if cfg.model == "ngram":
        ncfg = NgramConfig()
        # the floor makes no choice on the validation tracks (nothing to stop early, no weight to pick), so it
        # learns from every annotated dance outside the held-out tracks: the strongest music-blind grammar there is
        model = NgramModel(ncfg, vocab.tokens).fit(part["train"] + part["valid"])
        hist = [
            {
                "epoch": 1,
                "train_loss": model.nll(part["train"] + part["valid"], vocab.allowed),
                "valid_loss": None,
                "lr": None,
            }
        ]
        run = Run(
            model=model, model_config=ncfg, history=hist, best_epoch=1, train_s=time.perf_counter() - t0, **run_args
        )
        run.scores = heldout_scores(run, part["test"], music)
        return run, part["test"]

    mcfg = model_config or ModelConfig(model=cfg.model)
    mcfg = ModelConfig(**{**asdict(mcfg), "model": cfg.model, "vocab_size": len(vocab)})
    valid = part["valid"] or [d for d in part["train"] if d.has_music]  # tiny datasets: no separate validation tracks
    one = ModelConfig(**{**asdict(mcfg), "members": 1})
    nets, history, best_epochs = [], [], []
    for k in range(mcfg.members):
        net, hist, best_epoch = _fit_network(one, part["train"], valid, music, vocab, cfg, cfg.seed + k, show_progress)
        nets.append(net)
        history += [{**h, "member": k} for h in hist] if mcfg.members > 1 else hist
        best_epochs.append(best_epoch)
    if mcfg.members == 1:
        model = nets[0]
    else:
        model = build(mcfg)
        for slot, net in zip(model.members, nets):
            slot.load_state_dict(net.state_dict())
    model.eval()
    best_epoch = int(round(float(np.mean(best_epochs))))
    run = Run(model=model, model_config=mcfg, history=history, best_epoch=best_epoch, **run_args)
    run.lm = NgramModel(NgramConfig(), vocab.tokens).fit(part["train"])
    if part["valid"]:
        run.lm_weight, run.selection = choose_lm_weight(run, part["valid"], music, cfg.lm_weights)
    run.train_s = time.perf_counter() - t0
    run.scores = heldout_scores(run, part["test"], music)
    return run, part["test"]


def _fit_network(
    mcfg: ModelConfig,
    train_set: list[Dance],
    valid: list[Dance],
    music: dict[str, TrackMusic],
    vocab: Vocabulary,
    cfg: TrainConfig,
    seed: int,
    show_progress: bool,
) -> tuple[torch.nn.Module, list[dict], int]:
    """One network trained from ``seed`` with early stopping on ``valid``: the best epoch's weights, the history
    and that epoch."""
    torch.manual_seed(seed)
    model = build(mcfg)
    if mcfg.end_length_prior:
        lengths: dict[str, list[int]] = {}
        for d in train_set:
            lengths.setdefault(d.dance_type, []).append(d.total_beats)
        model.set_end_prior(lengths)
    opt = torch.optim.RMSprop(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, mode="min", patience=cfg.lr_patience, factor=cfg.lr_factor)
    rng = np.random.default_rng(seed)
    best, best_state, best_epoch, history = float("inf"), None, 0, []
    bar = tqdm(range(1, cfg.epochs + 1), desc=f"train {cfg.model}", unit="epoch", disable=not show_progress)
    for epoch in bar:
        model.train()
        total, n = 0.0, 0
        order = rng.permutation(len(train_set))
        for i in range(0, len(order), cfg.batch_dances):
            b = make_batch([train_set[j] for j in order[i : i + cfg.batch_dances]], music, vocab, mcfg, cfg, rng)
            loss, tok, nt, _, _ = batch_loss(model, b, cfg.start_weight)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            opt.step()
            total, n = total + tok, n + nt
        vloss = _valid_loss(model, valid, music, vocab, mcfg, cfg)
        sched.step(vloss)
        history.append(
            {"epoch": epoch, "train_loss": total / max(n, 1), "valid_loss": vloss, "lr": opt.param_groups[0]["lr"]}
        )
        if vloss < best - 1e-6:
            best, best_epoch = vloss, epoch
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        bar.set_postfix(train=f"{total / max(n, 1):.3f}", valid=f"{vloss:.3f}", best=best_epoch)
        if epoch - best_epoch >= cfg.patience:
            break
    model.load_state_dict(best_state)
    model.eval()
    return model, history, best_epoch


def heldout_scores(run: Run, test: list[Dance], music: dict[str, TrackMusic]) -> dict:
    """BLEU (both forms) and the choreographer metrics on the held-out dances, each generated over its expert span."""
    if not test:
        return {}
    from choreo.baselines.cau.generate import Bounds, generate
    from choreo.baselines.cau.metrics import DanceOutcome, dance_metrics

    outs = []
    for d in test:
        g = generate(
            run.model,
            run.vocab,
            music[d.track_id],
            d.dance_type,
            bounds=Bounds(start_beat=d.start_beat, end_beat=int(d.start_beat) + d.total_beats),
            **run.decoding(),
        )
        outs.append(
            DanceOutcome(
                d.dance_type,
                g.with_waits(),
                d.with_waits(),
                g.start_beat,
                int(d.start_beat),
                g.total_beats,
                d.total_beats,
                [run.vocab.dance_type.get(t) for t in g.tokens],
            )
        )
    return {"mode": "span", **dance_metrics(outs)[0].row()}


def choose_lm_weight(
    run: Run, valid: list[Dance], music: dict[str, TrackMusic], weights: tuple[float, ...]
) -> tuple[float, list[dict]]:
    """The fusion weight with the best steps-only BLEU-4 on the validation dances, each generated over its expert
    span."""
    from choreo.baselines.cau.generate import Bounds, generate
    from choreo.baselines.cau.metrics import bleu_scores

    seen = []
    for w in weights:
        hyps = [
            generate(
                run.model,
                run.vocab,
                music[d.track_id],
                d.dance_type,
                lm=run.lm,
                lm_weight=w,
                bounds=Bounds(start_beat=d.start_beat, end_beat=int(d.start_beat) + d.total_beats),
            ).tokens
            for d in valid
        ]
        score = bleu_scores([[t for t in h if t != "NIL"] or ["-"] for h in hyps], [d.steps_only() for d in valid])[0][
            4
        ]
        seen.append({"lm_weight": w, "valid_bleu4_steps": score})
    best = max(seen, key=lambda r: (r["valid_bleu4_steps"], -r["lm_weight"]))
    return float(best["lm_weight"]), seen


RUN_FILE, WEIGHTS_FILE = "run.json", "weights.safetensors"
RUN_FORMAT = 2


# What a run's folder holds: save_run's files, and the dances a cross-validation fold generated (protocol.crossval).
RUN_FILES = (RUN_FILE, WEIGHTS_FILE, "history.json", "loss.html", "generated.json")


def check_run_destination(out: Path) -> None:
    """Refuse, before any training, a destination a run cannot replace whole: a file, or a folder holding files of
    something else (a run's folder is replaced whole, so no file of the old run stays beside the new one)."""
    out = Path(out)
    if out.is_file():
        raise DatasetError(f"{out}: is a file; a run is written as a folder")
    check_output_path(out, folder=True)
    if out.is_dir():
        other = sorted(p.name for p in out.iterdir() if p.name not in RUN_FILES)
        if other:
            raise DatasetError(
                f"{out}: holds files that are not a run's ({', '.join(other[:5])}); choose a new or empty folder, "
                "or the folder of a run to replace"
            )


def save_run(run: Run, out: Path) -> None:
    """Write the run as data only: ``run.json`` (config, vocabulary, split, the n-gram's sequences) and
    ``weights.safetensors``.

    Runs are shared between people, so nothing in them may execute on loading: no pickle anywhere. The files are
    written into a new folder beside ``out`` that then takes its place: a run replaced is replaced whole (an n-gram
    run does not keep the weights of the network that was there), and a run cut short leaves the old one.
    """
    out = Path(out)
    check_run_destination(out)
    if out.is_symlink():  # the run goes where the link points; the link stays
        out = out.resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.is_dir() and os.path.ismount(out):  # a mount point cannot be moved aside: its run files are replaced
        _replace_in_place(run, out)
        return
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        share_like_open(tmp, directory=True)  # as mkdir would make it: a shared run stays readable to colleagues
        _write_run(run, tmp)
        if out.exists():
            old = tmp.with_name(tmp.name + ".old")
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _replace_in_place(run: Run, out: Path) -> None:
    """Each run file written beside, then moved over its old copy; an old run's file the new run lacks is removed."""
    tmp = Path(tempfile.mkdtemp(prefix=".run.", suffix=".tmp", dir=out))
    try:
        _write_run(run, tmp)
        for name in RUN_FILES:
            if (tmp / name).exists():
                share_like_open(tmp / name)
                os.replace(tmp / name, out / name)
            else:
                (out / name).unlink(missing_ok=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _write_run(run: Run, out: Path) -> None:
    is_ngram = isinstance(run.model, NgramModel)
    meta = {
        "format": RUN_FORMAT,
        "kind": "ngram" if is_ngram else run.model_config.model,
        "model_config": asdict(run.model_config),
        "train_config": asdict(run.train_config),
        "vocab": run.vocab.to_json(),
        "split": asdict(run.split),
        "tempo": run.tempo,
        "manifest_checksum": run.manifest_checksum,
        "best_epoch": run.best_epoch,
        "train_s": run.train_s,
        "ngram_state": run.model.state() if is_ngram else None,
        "lm_state": run.lm.state() if run.lm is not None else None,
        "lm_weight": run.lm_weight,
        "selection": run.selection,
        "trained_on": run.trained_on,
        # who approved what it learnt from (each dance's in trained_on): accounts, or names before accounts
        "approved_by": sorted({str(d["approved_by"]) for d in run.trained_on if d.get("approved_by")}),
        "dataset_revision": run.dataset_revision,
        "dataset_path": run.dataset_path,
        "scores": run.scores,
    }
    if not is_ngram:
        save_file({k: v.detach().contiguous() for k, v in run.model.state_dict().items()}, str(out / WEIGHTS_FILE))
    (out / RUN_FILE).write_text(json.dumps(meta, indent=1))
    (out / "history.json").write_text(json.dumps(run.history, indent=1))
    _loss_curve(run).write_html(out / "loss.html", include_plotlyjs=True)


def _loss_curve(run: Run):
    import plotly.graph_objects as go

    fig = go.Figure()
    members = sorted({h.get("member", 0) for h in run.history})
    for k in members:  # an ensemble's members each trained alone: one pair of curves each
        hist = [h for h in run.history if h.get("member", 0) == k]
        ep = [h["epoch"] for h in hist]
        tag = f" (member {k})" if len(members) > 1 else ""
        fig.add_trace(go.Scatter(x=ep, y=[h["train_loss"] for h in hist], name="train" + tag))
        fig.add_trace(go.Scatter(x=ep, y=[h["valid_loss"] for h in hist], name="validation" + tag))
    best = "mean best epoch" if len(members) > 1 else "best epoch"
    fig.add_vline(x=run.best_epoch, line_dash="dot", annotation_text=f"{best} {run.best_epoch}")
    fig.update_layout(
        title=f"{run.train_config.model}: negative log-likelihood per token",
        xaxis_title="epoch",
        yaxis_title="NLL [nats]",
    )
    return fig


def _tempo_range(dance_type: str, v) -> tuple[float, float]:
    """A run's stored tempo range of a type, [slowest, fastest] bpm; ValueError for anything else."""
    try:
        lo, hi = (float(x) for x in v)
    except (TypeError, ValueError):
        lo = hi = float("nan")
    if not 0 < lo <= hi < float("inf"):
        raise ValueError(f"the tempo range of {dance_type} is {v!r}, not [slowest, fastest] bpm")
    return lo, hi


def load_run(path: Path) -> Run:
    """Read a run written by :func:`save_run`; only JSON and safetensors are read, so a shared run cannot run code."""
    d = Path(path)
    if d.is_file():
        if d.name != RUN_FILE:
            raise DatasetError(f"{d}: is a file, not a run; give the run's folder (or its {RUN_FILE})")
        d = d.parent
    meta_p = d / RUN_FILE
    if not meta_p.exists():  # a FIFO, device or folder named run.json is refused by read_meta, by what it is
        if (d / "model.pt").exists():
            raise DatasetError(
                f"{d / 'model.pt'}: pickle checkpoints are not loaded (a pickle can run code); "
                f"retrain with 'choreo train cau' to get {RUN_FILE} and {WEIGHTS_FILE}"
            )
        raise DatasetError(f"{d}: no {RUN_FILE}; train a run with 'choreo train cau'")
    from choreo.baselines.cau.runfolder import check_weights, read_meta

    ck = read_meta(meta_p)  # bounded, strict JSON, every field's type and size checked (run files are shared)
    if not isinstance(ck, dict) or ck.get("format") != RUN_FORMAT:
        raise DatasetError(
            f"{meta_p}: not a run of this toolkit (format {ck.get('format') if isinstance(ck, dict) else None!r}, "
            f"expected {RUN_FORMAT})"
        )
    try:
        vocab = Vocabulary.from_json(ck["vocab"])
        tc = TrainConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in ck["train_config"].items()})
        split = Split(**ck["split"])
        if ck["kind"] == "ngram":
            cfg = NgramConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in ck["model_config"].items()})
            model = NgramModel.from_state(cfg, vocab.tokens, ck["ngram_state"])
        else:
            # runs saved before the end head read the music's end and the length prior
            saved = {"end_sees_track_end": False, "end_length_prior": False, **ck["model_config"]}
            cfg = ModelConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in saved.items()})
            check_weights(d / WEIGHTS_FILE, lambda: build(cfg))  # before anything is allocated
            model = build(cfg)
            model.load_state_dict(load_file(str(d / WEIGHTS_FILE)))
            model.eval()
        tempo = {k: _tempo_range(k, v) for k, v in ck["tempo"].items()}
        lm = NgramModel.from_state(NgramConfig(), vocab.tokens, ck["lm_state"]) if ck.get("lm_state") else None
    except FileNotFoundError:
        pickle = " (model.pt beside it is a pickle checkpoint, which is never loaded: a pickle can run code)"
        raise DatasetError(
            f"{d / WEIGHTS_FILE}: missing; the run is incomplete" + (pickle if (d / "model.pt").exists() else "")
        ) from None
    except (KeyError, TypeError, ValueError, RuntimeError, SafetensorError, AttributeError, IndexError) as exc:
        raise DatasetError(f"{d}: run files do not match this toolkit's models ({type(exc).__name__}: {exc})") from None
    return Run(
        model=model,
        model_config=cfg,
        train_config=tc,
        vocab=vocab,
        split=split,
        tempo=tempo,
        manifest_checksum=ck["manifest_checksum"],
        history=[],
        best_epoch=ck["best_epoch"],
        train_s=ck["train_s"],
        lm=lm,
        lm_weight=float(ck.get("lm_weight") or 0.0),
        selection=list(ck.get("selection") or []),
        trained_on=list(ck.get("trained_on") or []),
        dataset_revision=ck.get("dataset_revision"),
        dataset_path=str(ck.get("dataset_path") or ""),
        scores=dict(ck.get("scores") or {}),
    )
