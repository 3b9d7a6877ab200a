"""ChoreoNet's CAU prediction model (Ye et al., ACM MM 2020, Sec. 4.1) and its two ablations.

* :class:`MusicEncoder`: the paper's local music encoder: strided Conv1d layers
  over the frame features, then a layer whose kernel spans the 10 s window, to a
  64-d feature m_t. It runs once over a whole track (each output sees the 10 s
  around it) and m_t at a step's beat is read from it by linear interpolation:
  the same function as encoding each step's window separately, without encoding
  overlapping windows again for every step.
* :class:`ChoreoNet`: a 128-d CAU embedding of the previous step, m_t and the
  step's position (bar position from the downbeat tracker, beats since the
  start, beats left when the span is known) fused by an MLP into a GRU,
  softmax over the vocabulary.
* :class:`NonRecurrent`: the GRU replaced by a causal CNN over the last steps.
* :class:`OneToOne`: no CAU context at all: an MLP from m_t and the position.
* :class:`Ensemble`: ``members`` networks of one of these, trained from different
  seeds; every decision (start, end, next step) is the mixture of theirs.

All three have a start head: a score for each of the first ``start_beats`` grid
beats from m_t there, its bar position and the dance type (softmax over beats),
so the start is one decision instead of a long chain of independent waits; and
an end head that scores each later beat as the dance's end from m_t there, its
bar position, the beats since the start and the type: the end comes from the
music and the type's usual length instead of one EOD decision per step, which a
decoder trained on one EOD per dance never takes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from choreo.baselines.cau.data import FEATURE_FPS, N_CHANNELS, WINDOW_S
from choreo.dataset.records import DANCE_TYPES

MAX_BAR = 4  # bar positions one-hot (up to 4 beats per bar)
PHRASE = 8  # beats since the start, one-hot modulo this (phrases of the release's dances are 8 beats)
BEAT_SCALE = 64.0  # beats counted in units of this for the scalar position features
N_POS = MAX_BAR + PHRASE + 1 + 2 + 1  # bar, phrase, elapsed, (remaining, known), music present


@dataclass
class ModelConfig:
    model: str = "choreonet"  # choreonet | nonrecurrent | onetoone
    vocab_size: int = 0
    in_channels: int = N_CHANNELS
    fps: int = FEATURE_FPS
    conv_channels: tuple[int, ...] = (32, 64, 64)  # stride 2 each: 25 fps -> 3.125 fps (0.32 s per output)
    conv_kernel: int = 5
    window_s: float = WINDOW_S
    music_dim: int = 64  # m_t
    embed_dim: int = 128  # CAU embedding
    fuse_dim: int = 128
    gru_units: int = 64
    context: int = 4  # NonRecurrent: previous steps its CNN sees
    dropout: float = 0.2
    start_beats: int = 128  # the start head scores grid beats 0..start_beats-1
    end_beats: int = 640  # the end head scores the beats 1..end_beats-1 after the start
    context_tokens: int = (
        3  # ChoreoNet/NonRecurrent read the embeddings of this many previous steps (the GRU keeps the rest)
    )
    use_music: bool = True  # False: m_t is zero everywhere (the ablation "without music")
    use_position: bool = True  # False: no bar/elapsed/remaining features
    # the end head also reads the music left after each candidate end: a Tango of the release dances until the
    # music stops (6-7 s before), a Waltz stops after 60-100 beats whatever follows; runs saved before it: False
    end_sees_track_end: bool = True
    # the end head scores on top of the type's length prior (lengths of the training dances, those without music
    # included): a fold holds two Tangos with music, too few for the head to learn that a Tango lasts 350-550
    # beats, while the five Tangos without music still tell how long one lasts; runs saved before it: False
    end_length_prior: bool = True
    members: int = 1  # > 1: an ensemble of that many networks of this config, trained from seeds seed, seed + 1, ...

    def to_json(self) -> dict:
        return asdict(self)

    @property
    def hop_s(self) -> float:
        return 2 ** len(self.conv_channels) / self.fps


def position_features(
    bar_pos: np.ndarray, elapsed: np.ndarray, remaining: np.ndarray | None, has_music: bool
) -> np.ndarray:
    """(T, N_POS) float32 for steps at bar positions (T,) 0.., beats since the start (T,), beats left (T,) or None."""
    T = len(elapsed)
    out = np.zeros((T, N_POS), dtype=np.float32)
    out[np.arange(T), np.minimum(bar_pos, MAX_BAR - 1)] = 1.0
    out[np.arange(T), MAX_BAR + (elapsed % PHRASE)] = 1.0
    out[:, MAX_BAR + PHRASE] = elapsed / BEAT_SCALE
    if remaining is not None:
        out[:, MAX_BAR + PHRASE + 1] = np.maximum(remaining, 0) / BEAT_SCALE
        out[:, MAX_BAR + PHRASE + 2] = 1.0
    out[:, -1] = float(has_music)
    return out


LENGTH_BANDWIDTH = 0.15  # of the length prior, in log beats: a dance of 80 beats makes 68-92 beats likely
LENGTH_TAIL, LENGTH_TAIL_BANDWIDTH = 0.02, 1.0  # a broad kernel's share: no length ruled out, and of two lengths
# far from every dance the nearer one is likelier (music shorter than any Tango of the data: dance to its end)


def length_log_prior(lengths_beats: dict[str, list[int]], n_beats: int) -> np.ndarray:
    """(types, n_beats) log-probability that a dance lasts e = 0..n_beats-1 beats, per type in DANCE_TYPES order: a
    Gaussian kernel density over the log length of that type's dances (LENGTH_BANDWIDTH), mixed with LENGTH_TAIL of
    the same with LENGTH_TAIL_BANDWIDTH; uniform for a type without dances. e = 0 is never a length (-inf)."""
    e = np.arange(n_beats, dtype=np.float64)
    out = np.full((len(DANCE_TYPES), n_beats), -np.log(n_beats - 1))
    log_e = np.log(np.maximum(e, 1.0))

    def density(ls: np.ndarray, bandwidth: float) -> np.ndarray:
        z = (log_e[:, None] - ls[None, :]) / bandwidth  # (n_beats, n_dances)
        d = np.exp(-0.5 * z**2).sum(axis=1)
        d[0] = 0.0
        return d / d.sum()

    for k, t in enumerate(DANCE_TYPES):
        ls = np.log(np.asarray([n for n in lengths_beats.get(t, []) if n > 0], dtype=np.float64))
        if len(ls):
            mix = (1 - LENGTH_TAIL) * density(ls, LENGTH_BANDWIDTH) + LENGTH_TAIL * density(ls, LENGTH_TAIL_BANDWIDTH)
            with np.errstate(divide="ignore"):
                out[k] = np.log(mix)
    out[:, 0] = -np.inf
    return out.astype(np.float32)


def _end_extra(cfg: ModelConfig) -> int:
    """Inputs of the end head besides m_t, the bar and the type: elapsed beats (and squared) unless the length prior
    gives the length, and the music left (minutes, near-end) when it reads the track's end."""
    return (0 if cfg.end_length_prior else 2) + (2 if cfg.end_sees_track_end else 0)


class MusicEncoder(nn.Module):
    """(B, 16, N) frames at ``fps`` -> (B, music_dim, L) at 1/hop_s, each output summarising the 10 s around it."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        layers, c = [], cfg.in_channels
        for out in cfg.conv_channels:
            # BatchNorm keeps the ReLUs alive: without it some seeds start with a music feature so
            # large and constant that training stalls at the marginal distribution.
            layers += [
                nn.Conv1d(c, out, cfg.conv_kernel, stride=2, padding=cfg.conv_kernel // 2),
                nn.BatchNorm1d(out),
                nn.ReLU(),
            ]
            c = out
        self.conv = nn.Sequential(*layers)
        k = int(round(cfg.window_s / cfg.hop_s)) | 1  # odd, so output j is centred on its window
        self.window = nn.Sequential(
            nn.Conv1d(c, 64, k, padding=k // 2), nn.ReLU(), nn.Dropout(cfg.dropout), nn.Conv1d(64, cfg.music_dim, 1)
        )
        self.norm = nn.LayerNorm(cfg.music_dim)
        self.hop_s = cfg.hop_s

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.window(self.conv(x))  # (B, 16, N) -> (B, 64, N/8) -> (B, music_dim, L = N/8)
        return self.norm(h.transpose(1, 2)).transpose(1, 2)  # (B, music_dim, L)

    def at(self, enc: torch.Tensor, times_s: torch.Tensor) -> torch.Tensor:
        """m_t at ``times_s`` (B, T) [s] from ``enc`` (B, D, L), linearly interpolated: (B, T, D)."""
        L = enc.shape[2]
        pos = (times_s / self.hop_s).clamp(0, L - 1)
        j0 = pos.floor().long().clamp(0, L - 1)
        j1 = (j0 + 1).clamp(max=L - 1)
        w = (pos - j0.float()).unsqueeze(-1)  # (B, T, 1)
        e = enc.transpose(1, 2)  # (B, L, D)
        g0 = torch.gather(e, 1, j0.unsqueeze(-1).expand(-1, -1, e.shape[2]))
        g1 = torch.gather(e, 1, j1.unsqueeze(-1).expand(-1, -1, e.shape[2]))
        return g0 * (1 - w) + g1 * w


class _Base(nn.Module):
    """The music encoder and the start head, shared by the three models."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = MusicEncoder(cfg)
        self.type_embed = nn.Embedding(len(DANCE_TYPES), 8)
        self.start_head = nn.Sequential(
            nn.Linear(cfg.music_dim + MAX_BAR + 1 + 8, 64), nn.ReLU(), nn.Dropout(cfg.dropout), nn.Linear(64, 1)
        )
        self.end_head = nn.Sequential(
            nn.Linear(cfg.music_dim + MAX_BAR + 8 + _end_extra(cfg), 64),
            nn.ReLU(),
            nn.Dropout(cfg.dropout),
            nn.Linear(64, 1),
        )

        if cfg.end_length_prior:
            # (types, end_beats) log P(the dance lasts e beats | type), set from the training dances (set_end_prior)
            self.register_buffer("end_prior", torch.zeros(len(DANCE_TYPES), cfg.end_beats))

    def set_end_prior(self, lengths_beats: dict[str, list[int]]) -> None:
        """Fix the length prior from the training dances' lengths per type [beats] (before training: the head then
        learns what the music and the grid add to it)."""
        self.end_prior.copy_(torch.from_numpy(length_log_prior(lengths_beats, self.cfg.end_beats)))

    def music(self, enc: torch.Tensor | None, times_s: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
        """(B, T, music_dim) m_t at the steps' times; zero where the music is absent (present (B,) bool) or unused."""
        B, T = times_s.shape
        if enc is None or not self.cfg.use_music:
            return torch.zeros(B, T, self.cfg.music_dim)
        return self.encoder.at(enc, times_s) * present.float().view(B, 1, 1)

    def start_logits(
        self,
        enc: torch.Tensor,
        beat_times_s: torch.Tensor,
        bar_onehot: torch.Tensor,
        type_idx: torch.Tensor,
        valid: torch.Tensor,
    ) -> torch.Tensor:
        """Scores of the start beat: enc (B, D, L), the first S grid beats' times (B, S) [s], bar one-hot (B, S, 4),
        type (B,), valid (B, S) bool -> (B, S) logits (-inf where not a beat of the track)."""
        B, S = beat_times_s.shape
        m = self.music(enc, beat_times_s, torch.ones(B, dtype=torch.bool))  # (B, S, D)
        where = (torch.arange(S, dtype=torch.float32) / self.cfg.start_beats).view(1, S, 1).expand(B, S, 1)
        ty = self.type_embed(type_idx).unsqueeze(1).expand(B, S, -1)  # (B, S, 8)
        logits = self.start_head(
            torch.cat([m, bar_onehot if self.cfg.use_position else torch.zeros_like(bar_onehot), where, ty], dim=-1)
        )[..., 0]
        return logits.masked_fill(~valid, float("-inf"))

    def end_logits(
        self,
        enc: torch.Tensor,
        beat_times_s: torch.Tensor,
        bar_onehot: torch.Tensor,
        elapsed: torch.Tensor,
        type_idx: torch.Tensor,
        valid: torch.Tensor,
        track_end_s: torch.Tensor,
    ) -> torch.Tensor:
        """Scores of the end beat among E candidates: their times (B, E) [s], bar one-hot (B, E, 4), beats since the
        start (B, E), type (B,), valid (B, E), the music's end (B,) [s] -> (B, E) logits."""
        B, E = beat_times_s.shape
        m = self.music(enc, beat_times_s, torch.ones(B, dtype=torch.bool))  # (B, E, D)
        x = elapsed.float().unsqueeze(-1) / 64.0  # (B, E, 1)
        ty = self.type_embed(type_idx).unsqueeze(1).expand(B, E, -1)
        bar = bar_onehot if self.cfg.use_position else torch.zeros_like(bar_onehot)
        # with the prior the length is the prior's: a head shared by the types and fed the elapsed beats learns
        # the Waltz's 80 beats from 28 Waltzes and ends a Tango there too, whatever the prior says
        parts = [m, bar, ty] if self.cfg.end_length_prior else [m, bar, x, x * x, ty]
        if self.cfg.end_sees_track_end:
            left_s = (track_end_s.view(B, 1, 1) - beat_times_s.unsqueeze(-1)).clamp(min=0.0)  # (B, E, 1)
            parts += [left_s / 60.0, torch.exp(-left_s / 10.0)]  # minutes left, and "the music is about to stop"
        logits = self.end_head(torch.cat(parts, dim=-1))[..., 0]
        if self.cfg.end_length_prior:
            logits = logits + self.end_prior[type_idx, :E]  # (B, E): the head corrects the type's prior
        return logits.masked_fill(~valid, float("-inf"))

    def _pos(self, pos: torch.Tensor) -> torch.Tensor:
        if self.cfg.use_position:
            return pos
        keep = torch.zeros(N_POS)
        keep[-1] = 1.0  # the music-present flag is not a position
        return pos * keep


class _Tokens(_Base):
    """Models that read the previous steps: the embeddings of the last ``context_tokens`` of them."""

    def __init__(self, cfg: ModelConfig):
        super().__init__(cfg)
        self.embed = nn.Embedding(cfg.vocab_size, cfg.embed_dim, padding_idx=0)
        n_in = cfg.music_dim + cfg.embed_dim * cfg.context_tokens + N_POS
        self.fuse = nn.Sequential(nn.Linear(n_in, cfg.fuse_dim), nn.ReLU(), nn.Dropout(cfg.dropout))

    def _x(self, m: torch.Tensor, prev: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """m (B, T, D), prev (B, T, context_tokens) ids (most recent first), pos (B, T, N_POS) -> (B, T, fuse_dim)."""
        e = self.embed(prev).flatten(2)  # (B, T, context_tokens * embed_dim)
        return self.fuse(torch.cat([m, e, self._pos(pos)], dim=-1))


class ChoreoNet(_Tokens):
    def __init__(self, cfg: ModelConfig):
        super().__init__(cfg)
        self.gru = nn.GRU(cfg.fuse_dim, cfg.gru_units, batch_first=True)
        self.head = nn.Sequential(nn.Dropout(cfg.dropout), nn.Linear(cfg.gru_units, cfg.vocab_size))

    def forward(self, m: torch.Tensor, prev: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """m (B, T, music_dim), prev (B, T, context_tokens) token ids, pos (B, T, N_POS) -> logits (B, T, V)."""
        h, _ = self.gru(self._x(m, prev, pos))  # (B, T, fuse_dim) -> (B, T, units)
        return self.head(h)

    def step(self, m: torch.Tensor, prev: torch.Tensor, pos: torch.Tensor, state):
        """One generation step: m (B, music_dim), prev (B, context_tokens), pos (B, N_POS) -> logits (B, V), new
        state."""
        h, state = self.gru(self._x(m[:, None], prev[:, None], pos[:, None]), state)  # (B, 1, units)
        return self.head(h[:, 0]), state


class NonRecurrent(_Tokens):
    def __init__(self, cfg: ModelConfig):
        super().__init__(cfg)
        k = cfg.context // 2 + 1  # two causal layers of kernel k see 2k - 1 = context + 1 steps
        self.k = k
        self.conv1 = nn.Conv1d(cfg.fuse_dim, cfg.gru_units, k)
        self.conv2 = nn.Conv1d(cfg.gru_units, cfg.gru_units, k)
        self.head = nn.Sequential(nn.Dropout(cfg.dropout), nn.Linear(cfg.gru_units, cfg.vocab_size))

    def _cnn(self, x: torch.Tensor) -> torch.Tensor:
        x = x.transpose(1, 2)  # (B, C, T)
        x = F.relu(self.conv1(F.pad(x, (self.k - 1, 0))))  # causal: only current and earlier steps
        x = F.relu(self.conv2(F.pad(x, (self.k - 1, 0))))
        return x.transpose(1, 2)  # (B, T, units)

    def forward(self, m: torch.Tensor, prev: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        return self.head(self._cnn(self._x(m, prev, pos)))  # (B, T, fuse_dim) -> (B, T, V)

    def step(self, m: torch.Tensor, prev: torch.Tensor, pos: torch.Tensor, state):
        """state: the fused inputs of the last steps (B, <=2k-1, fuse_dim), the CNN's whole view."""
        x = self._x(m[:, None], prev[:, None], pos[:, None])
        state = x if state is None else torch.cat([state, x], dim=1)[:, -(2 * self.k - 1) :]
        return self.head(self._cnn(state)[:, -1]), state


class OneToOne(_Base):
    def __init__(self, cfg: ModelConfig):
        super().__init__(cfg)
        self.head = nn.Sequential(
            nn.Linear(cfg.music_dim + N_POS, cfg.gru_units),
            nn.ReLU(),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.gru_units, cfg.vocab_size),
        )

    def forward(self, m: torch.Tensor, prev: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([m, self._pos(pos)], dim=-1))  # (B, T, V); prev is ignored by design

    def step(self, m: torch.Tensor, prev: torch.Tensor, pos: torch.Tensor, state):
        return self.head(torch.cat([m, self._pos(pos)], dim=-1)), None


MODELS = {"choreonet": ChoreoNet, "nonrecurrent": NonRecurrent, "onetoone": OneToOne}


def _mixture(log_probs: list[torch.Tensor]) -> torch.Tensor:
    """log of the mean of the members' probabilities, from their (..., V) log-probabilities."""
    return torch.logsumexp(torch.stack(log_probs), dim=0) - float(np.log(len(log_probs)))


class Ensemble(nn.Module):
    """``cfg.members`` networks of one config, each trained alone from its own seed; decoding mixes them.

    A fold of the release trains on about 40 dances, so one network's choices depend much on its seed;
    the mean of several networks' probabilities (as ensembles of translation models are decoded) is
    steadier. It offers the single models' decoding interface: the encoding is the members' encodings
    stacked on the channel axis, and the step, start and end scores are log-probabilities of the mixture.
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        one = ModelConfig(**{**asdict(cfg), "members": 1})
        self.members = nn.ModuleList(MODELS[cfg.model](one) for _ in range(cfg.members))

    @property
    def encoder(self):
        return self.encode

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 16, N) -> (B, members * music_dim, L), each member's encoding in turn."""
        return torch.cat([m.encoder(x) for m in self.members], dim=1)

    def _split(self, enc: torch.Tensor | None) -> list[torch.Tensor | None]:
        return [None] * len(self.members) if enc is None else list(enc.chunk(len(self.members), dim=1))

    def music(self, enc: torch.Tensor | None, times_s: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
        """(B, T, members * music_dim): each member's m_t from its own encoding."""
        return torch.cat([m.music(e, times_s, present) for m, e in zip(self.members, self._split(enc))], dim=-1)

    def step(self, m: torch.Tensor, prev: torch.Tensor, pos: torch.Tensor, state):
        """m (B, members * music_dim), prev (B, context_tokens), pos (B, N_POS), state: one per member (or None)
        -> (B, V) log-probabilities of the mixture, the members' new states."""
        states = state if state is not None else [None] * len(self.members)
        out, new = [], []
        for net, mi, st in zip(self.members, m.chunk(len(self.members), dim=-1), states):
            logits, s = net.step(mi, prev, pos, st)
            out.append(torch.log_softmax(logits, dim=-1))
            new.append(s)
        return _mixture(out), new

    def start_logits(self, enc, beat_times_s, bar_onehot, type_idx, valid) -> torch.Tensor:
        """(B, S) log-probabilities of the start beat under the mixture (-inf where not a beat)."""
        return _mixture(
            [
                torch.log_softmax(net.start_logits(e, beat_times_s, bar_onehot, type_idx, valid), dim=-1)
                for net, e in zip(self.members, self._split(enc))
            ]
        )

    def end_logits(self, enc, beat_times_s, bar_onehot, elapsed, type_idx, valid, track_end_s) -> torch.Tensor:
        """(B, E) log-probabilities of the end beat under the mixture (-inf where not a candidate)."""
        return _mixture(
            [
                torch.log_softmax(
                    net.end_logits(e, beat_times_s, bar_onehot, elapsed, type_idx, valid, track_end_s), dim=-1
                )
                for net, e in zip(self.members, self._split(enc))
            ]
        )


def build(cfg: ModelConfig) -> nn.Module:
    if cfg.model not in MODELS:
        raise ValueError(f"unknown model {cfg.model!r}; choose one of {sorted(MODELS)} or 'ngram'")
    if cfg.members < 1:
        raise ValueError(f"an ensemble needs at least one member, not {cfg.members}")
    return MODELS[cfg.model](cfg) if cfg.members == 1 else Ensemble(cfg)
