"""ChoreoNet's CAU prediction model (Ye et al., ACM MM 2020, Sec. 4.1) and its two ablations.

* :class:`ChoreoNet`: local music encoder (5 Conv1d + ReLU, then an MLP to a
  64-d feature m_t), a 128-d CAU embedding, previous CAU and m_t fused by an MLP
  into a GRU of 64 units, softmax over the vocabulary.
* :class:`NonRecurrent`: the GRU replaced by a causal CNN over the last predicted
  CAUs (receptive field ``context`` steps, no hidden state).
* :class:`OneToOne`: no CAU context at all: an MLP from m_t to the vocabulary.

All take windows (B, T, 14, 1000) and previous tokens (B, T) and return logits
(B, T, V); :meth:`step` advances generation one token at a time from the
encoded music m_t (generation encodes every beat's window once, in one batch).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from baselines.cau.data import N_CHANNELS, N_FRAMES


@dataclass
class ModelConfig:
    model: str = "choreonet"  # choreonet | nonrecurrent | onetoone
    vocab_size: int = 0
    in_channels: int = N_CHANNELS
    n_frames: int = N_FRAMES
    conv_channels: tuple[int, ...] = (32, 64, 64, 64, 64)
    conv_kernel: int = 5
    music_dim: int = 64  # m_t
    embed_dim: int = 128  # CAU embedding
    fuse_dim: int = 128
    gru_units: int = 64
    context: int = 4  # NonRecurrent: previous CAUs its CNN sees
    dropout: float = 0.1

    def to_json(self) -> dict:
        return asdict(self)


class MusicEncoder(nn.Module):
    """(N, 14, 1000) music window -> (N, music_dim): 5 strided Conv1d (+ BatchNorm) + ReLU, then an MLP."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        layers, c, n = [], cfg.in_channels, cfg.n_frames
        for out in cfg.conv_channels:
            # BatchNorm keeps the ReLUs alive: without it some seeds start with a music feature so
            # large and constant that training stalls at the marginal distribution (seen on the release).
            layers += [nn.Conv1d(c, out, cfg.conv_kernel, stride=2, padding=cfg.conv_kernel // 2), nn.BatchNorm1d(out), nn.ReLU()]
            c, n = out, (n + 1) // 2
        self.conv = nn.Sequential(*layers)
        self.mlp = nn.Sequential(nn.Flatten(), nn.Dropout(cfg.dropout), nn.Linear(c * n, 128), nn.ReLU(), nn.Linear(128, cfg.music_dim), nn.LayerNorm(cfg.music_dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.conv(x))  # (N, 14, 1000) -> (N, 64, 32) -> (N, music_dim)


class _Base(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = MusicEncoder(cfg)

    def encode(self, windows: torch.Tensor) -> torch.Tensor:
        B, T = windows.shape[:2]
        return self.encoder(windows.reshape(B * T, *windows.shape[2:])).reshape(B, T, -1)  # (B, T, music_dim)


class ChoreoNet(_Base):
    def __init__(self, cfg: ModelConfig):
        super().__init__(cfg)
        self.embed = nn.Embedding(cfg.vocab_size, cfg.embed_dim, padding_idx=0)
        self.fuse = nn.Sequential(nn.Linear(cfg.music_dim + cfg.embed_dim, cfg.fuse_dim), nn.ReLU())
        self.gru = nn.GRU(cfg.fuse_dim, cfg.gru_units, batch_first=True)
        self.head = nn.Linear(cfg.gru_units, cfg.vocab_size)

    def forward(self, windows: torch.Tensor, prev: torch.Tensor) -> torch.Tensor:
        m = self.encode(windows)  # (B, T, 64)
        x = self.fuse(torch.cat([m, self.embed(prev)], dim=-1))  # (B, T, 128)
        h, _ = self.gru(x)  # (B, T, 64)
        return self.head(h)  # (B, T, V)

    def step(self, m: torch.Tensor, prev: torch.Tensor, state):
        """One generation step: encoded music m (B, music_dim), prev (B,) -> logits (B, V), new state."""
        x = self.fuse(torch.cat([m, self.embed(prev)], dim=-1)).unsqueeze(1)  # (B, 1, 128)
        h, state = self.gru(x, state)
        return self.head(h[:, 0]), state


class NonRecurrent(_Base):
    def __init__(self, cfg: ModelConfig):
        super().__init__(cfg)
        self.embed = nn.Embedding(cfg.vocab_size, cfg.embed_dim, padding_idx=0)
        self.fuse = nn.Sequential(nn.Linear(cfg.music_dim + cfg.embed_dim, cfg.fuse_dim), nn.ReLU())
        k = cfg.context // 2 + 1  # two causal layers of kernel k see 2k - 1 = context + 1 steps
        self.k = k
        self.conv1 = nn.Conv1d(cfg.fuse_dim, cfg.gru_units, k)
        self.conv2 = nn.Conv1d(cfg.gru_units, cfg.gru_units, k)
        self.head = nn.Linear(cfg.gru_units, cfg.vocab_size)

    def _cnn(self, x: torch.Tensor) -> torch.Tensor:
        x = x.transpose(1, 2)  # (B, C, T)
        x = F.relu(self.conv1(F.pad(x, (self.k - 1, 0))))  # causal: only current and earlier steps
        x = F.relu(self.conv2(F.pad(x, (self.k - 1, 0))))
        return x.transpose(1, 2)  # (B, T, units)

    def forward(self, windows: torch.Tensor, prev: torch.Tensor) -> torch.Tensor:
        x = self.fuse(torch.cat([self.encode(windows), self.embed(prev)], dim=-1))  # (B, T, 128)
        return self.head(self._cnn(x))  # (B, T, V)

    def step(self, m: torch.Tensor, prev: torch.Tensor, state):
        """state: the fused inputs of the last steps (B, <=2k-1, 128), the CNN's whole view."""
        x = self.fuse(torch.cat([m, self.embed(prev)], dim=-1)).unsqueeze(1)
        state = x if state is None else torch.cat([state, x], dim=1)[:, -(2 * self.k - 1):]
        return self.head(self._cnn(state)[:, -1]), state


class OneToOne(_Base):
    def __init__(self, cfg: ModelConfig):
        super().__init__(cfg)
        self.head = nn.Sequential(nn.Linear(cfg.music_dim, cfg.gru_units), nn.ReLU(), nn.Linear(cfg.gru_units, cfg.vocab_size))

    def forward(self, windows: torch.Tensor, prev: torch.Tensor) -> torch.Tensor:
        return self.head(self.encode(windows))  # (B, T, V); prev is ignored by design

    def step(self, m: torch.Tensor, prev: torch.Tensor, state):
        return self.head(m), None


MODELS = {"choreonet": ChoreoNet, "nonrecurrent": NonRecurrent, "onetoone": OneToOne}


def build(cfg: ModelConfig) -> nn.Module:
    if cfg.model not in MODELS:
        raise ValueError(f"unknown model {cfg.model!r}; choose one of {sorted(MODELS)} or 'ngram'")
    return MODELS[cfg.model](cfg)
