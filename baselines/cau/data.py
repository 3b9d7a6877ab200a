"""Training data for CAU prediction: token sequences on the beat grid, with the music around each step.

A dance becomes the token sequence the paper generates (ChoreoNet, Sec. 5):
``NIL`` once per grid beat before the dance starts (waiting for the start),
then the dance's CAUs, then ``EOD``. The decoder reads the start-of-dance token
of the dance's type (``SOD-W`` for a Waltz; see :func:`sod`) followed by the
sequence shifted by one. Token ``k`` sits at a grid beat ``b_k`` (NILs at 0, 1,
2, ...; a step at its start beat; ``EOD`` where the last step ends) and sees the
music in ``[t(b_k) - 5 s, t(b_k) + 5 s)``: deep chroma (10 fps, repeated to 100
fps) and the beat and onset activations (100 fps), as a (14, 1000) window.

Splits are by track, never a track on both sides.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from dataset.choreography import latest
from dataset.music.align import align_dance
from dataset.music.extract import ACT_FPS, CHROMA_FPS
from dataset.music.pipeline import load_activations, load_grid
from dataset.store import Dataset, DatasetError

PAD, SOD, EOD, NIL = "<pad>", "SOD", "EOD", "NIL"


def sod(dance_type: str) -> str:
    """The start-of-dance token of a dance type.

    One SOD per type, so that the first decision knows the type: with a single SOD,
    Waltzes (which mostly start on the first beat) inherit the NIL waits that open
    most Cha-cha and Rumba dances, and a greedy decoder never leaves NIL.
    """
    return f"{SOD}-{dance_type}"
WINDOW_S = 5.0  # half-width of the music window (the paper's 10 s window)
N_FRAMES = int(2 * WINDOW_S * ACT_FPS)  # 1000 frames at 100 fps
N_CHANNELS = 14  # 12 chroma + beat + onset


@dataclass
class Vocabulary:
    """Tokens with their index, dance type (None: usable in any dance) and beats when generated."""

    tokens: list[str]
    dance_type: dict[str, str | None]
    beats: dict[str, int]  # beats a token advances the music by when generated

    @property
    def index(self) -> dict[str, int]:
        return {t: i for i, t in enumerate(self.tokens)}

    def __len__(self) -> int:
        return len(self.tokens)

    def allowed(self, dance_type: str) -> np.ndarray:
        """(V,) bool: tokens a dance of this type may generate (its CAUs, shared tokens, EOD)."""
        return np.array([t != PAD and not t.startswith(SOD) and self.dance_type.get(t) in (None, dance_type) for t in self.tokens])

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> "Vocabulary":
        return cls(list(d["tokens"]), dict(d["dance_type"]), {k: int(v) for k, v in d["beats"].items()})


def build_vocabulary(ds: Dataset) -> Vocabulary:
    """The library's CAUs plus SOD, EOD, NIL and the declared no-motion tokens.

    A token's generation beats are the beats it most often lasts in the current
    dances (the library's count when no dance uses it): the release uses HOLD for 2
    or 4 beats and some CAUs with other counts than their clips.
    """
    t = ds.read_tables(["caus", "choreographies", "steps"])
    lib = t["caus"].drop_duplicates("cau")
    ch = latest(t["choreographies"])
    st = t["steps"].merge(ch[["choreography_id", "revision"]], on=["choreography_id", "revision"])
    used = st.groupby("cau")["n_beats"].agg(lambda s: Counter(s.astype(int)).most_common(1)[0][0]).to_dict()
    from dataset.records import DANCE_TYPES

    tokens = [PAD, SOD, EOD, NIL] + [sod(t) for t in DANCE_TYPES]
    types: dict[str, str | None] = {PAD: None, SOD: None, EOD: None, NIL: None} | {sod(t): t for t in DANCE_TYPES}
    beats = {PAD: 0, SOD: 0, EOD: 0, NIL: 1} | {sod(t): 0 for t in DANCE_TYPES}
    for r in lib.sort_values(["kind", "cau"]).itertuples():
        if r.cau in tokens:
            continue
        nb = used.get(r.cau, None if pd.isna(r.n_beats) else int(r.n_beats))
        if nb is None:
            continue  # a token nobody uses and without beats cannot be generated
        tokens.append(str(r.cau))
        types[str(r.cau)] = None if pd.isna(r.dance_type) else str(r.dance_type)
        beats[str(r.cau)] = int(nb)
    return Vocabulary(tokens, types, beats)


@dataclass
class DanceExample:
    """One dance as model input."""

    name: str
    track_id: str
    dance_type: str
    tokens: list[str]  # NIL..., CAUs, EOD
    beat_of_token: np.ndarray  # (T,) grid beat of each token
    time_of_token: np.ndarray  # (T,) [s]
    windows: np.ndarray | None = None  # (T, 14, 1000) float32

    def references(self) -> list[str]:
        """The expert sequence as scored by BLEU (without SOD/EOD)."""
        return [t for t in self.tokens if t != EOD]


@dataclass
class TrackMusic:
    """What generation needs of a track: its grid and features."""

    track_id: str
    grid_s: np.ndarray  # (n_beats,) [s]
    act: np.ndarray  # (n_act, 2) beat, onset at 100 fps
    chroma: np.ndarray  # (n_chroma, 12) at 10 fps

    def beat_time(self, b: int) -> float:
        g = self.grid_s
        if b < len(g):
            return float(g[b])
        period = float(np.median(np.diff(g)))
        return float(g[-1] + (b - len(g) + 1) * period)

    def window(self, t_s: float) -> np.ndarray:
        """(14, 1000) music window centred on ``t_s``; zeros outside the audio."""
        out = np.zeros((N_CHANNELS, N_FRAMES), dtype=np.float32)
        a0 = int(round((t_s - WINDOW_S) * ACT_FPS))
        idx = np.arange(a0, a0 + N_FRAMES)
        ok = (idx >= 0) & (idx < len(self.act))
        out[12:, ok] = self.act[idx[ok]].T
        cidx = np.floor(idx * CHROMA_FPS / ACT_FPS).astype(int)
        cok = (cidx >= 0) & (cidx < len(self.chroma))
        out[:12, cok] = self.chroma[cidx[cok]].T
        return out


def track_music(ds: Dataset, track_id: str) -> TrackMusic:
    act = load_activations(ds, track_id)  # raises a clear DatasetError when features are missing
    _, grid = load_grid(ds, track_id)
    return TrackMusic(track_id, grid.times_s, np.stack([act.beat, act.onset], axis=1), act.chroma)


def dance_examples(ds: Dataset, vocab: Vocabulary | None = None, with_windows: bool = True) -> tuple[list[DanceExample], dict[str, TrackMusic], list[str]]:
    """Every current dance whose track has features, as examples; and the names skipped with why."""
    t = ds.read_tables(["tracks", "features", "choreographies", "steps"])
    ch = latest(t["choreographies"])
    have = set(t["features"]["audio_sha256"])
    tracks = t["tracks"].set_index("track_id")
    music: dict[str, TrackMusic] = {}
    out, skipped = [], []
    for r in ch.sort_values("name").itertuples():
        sha = tracks["sha256"].get(r.track_id)
        if not isinstance(sha, str) or sha not in have:
            skipped.append(f"{r.name}: track {r.track_id} has no features")
            continue
        if r.track_id not in music:
            music[r.track_id] = track_music(ds, r.track_id)
        m = music[r.track_id]
        steps = t["steps"][(t["steps"]["choreography_id"] == r.choreography_id) & (t["steps"]["revision"] == r.revision)].sort_values("position")
        if steps.empty:
            continue
        g = align_dance(float(r.start_s), None, int(steps["n_beats"].sum()), m.grid_s).nearest_beat
        tokens = [NIL] * g + [str(c) for c in steps["cau"]] + [EOD]
        beats = np.concatenate([np.arange(g), g + steps["start_beat"].to_numpy(int), [g + int(steps["n_beats"].sum())]])
        if vocab is not None:
            unknown = sorted(set(tokens) - set(vocab.tokens))
            if unknown:
                skipped.append(f"{r.name}: tokens {unknown} are not in the model's vocabulary")
                continue
        times = np.array([m.beat_time(int(b)) for b in beats])
        ex = DanceExample(str(r.name), str(r.track_id), str(r.dance_type), tokens, beats, times)
        if with_windows:
            ex.windows = np.stack([m.window(x) for x in times])
        out.append(ex)
    if not out:
        raise DatasetError(f"{ds.root}: no dance has music features; run 'choreo features {ds.root}' first" + (f" ({'; '.join(skipped[:3])})" if skipped else ""))
    return out, music, skipped


@dataclass
class Split:
    """Tracks of each side; saved with every run."""

    train: list[str]
    valid: list[str]
    test: list[str]
    seed: int
    fold: int | None = None
    n_folds: int | None = None
    notes: list[str] = field(default_factory=list)
    dance_types: list[str] = field(default_factory=list)  # types of the training dances

    def to_json(self) -> str:
        return json.dumps(asdict(self))


def split_tracks(track_ids: list[str], seed: int, n_test: int = 5, n_folds: int | None = None, fold: int | None = None, valid_share: float = 0.15) -> Split:
    """Held-out tracks by seed (``n_test`` of them, or fold ``fold`` of ``n_folds``), the rest train/valid."""
    ids = sorted(set(track_ids))
    rng = np.random.default_rng(seed)
    order = list(rng.permutation(ids))
    if n_folds:
        if not 0 <= (fold or 0) < n_folds:
            raise ValueError(f"fold {fold} is outside 0..{n_folds - 1}")
        test = [x for i, x in enumerate(order) if i % n_folds == (fold or 0)]
    else:
        test = order[:n_test]
    rest = [x for x in order if x not in test]
    n_valid = max(1, int(round(valid_share * len(rest)))) if len(rest) > 2 else 0
    valid, train = rest[:n_valid], rest[n_valid:]
    if not train:
        raise ValueError(f"{len(ids)} tracks are too few to split into train, validation and test")
    return Split(sorted(train), sorted(valid), sorted(test), seed, fold, n_folds)
