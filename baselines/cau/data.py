"""What CAU prediction learns from: the dances of a dataset, and the music of their tracks.

A dance is its CAU steps (each with its beats) and the grid beat it starts on.
The paper's token sequence (ChoreoNet, Sec. 5) is ``NIL`` once per grid beat
before the start, then the CAUs, then ``EOD``; here the start is a decision of
its own (a start head scores every grid beat), so the decoder reads only the
dance: the start-of-dance token of its type (``SOD-W``; see :func:`sod`), then
each CAU. Step ``k`` sits at grid beat ``b_k`` (the dance's start plus the beats
of the steps before it; ``EOD`` where the last step ends).

The music of a track is one array of frame features at :data:`FEATURE_FPS`
(deep chroma repeated from 10 fps, the beat, onset and both downbeat-RNN
activations from 100 fps, averaged in fours), with the track's beat grid and bar
positions. The encoder reads a 10 s window around each step's beat from it.

Every current dance takes part, also those whose music is absent: their steps
train the decoder (with the music marked absent), which is most of what a
dance type's grammar is learnt from. Splits are by track, never a track on both sides.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np
import pandas as pd

from choreo.dataset.choreography import latest, latest_index
from choreo.dataset.music.align import align_dance
from choreo.dataset.music.extract import ACT_FPS, CHROMA_FPS
from choreo.dataset.music.pipeline import DEFAULT_BEATS_PER_BAR, load_activations, load_grid
from choreo.dataset.music.placement import grid_beat_times
from choreo.dataset.records import DANCE_TYPES
from choreo.dataset.store import Dataset, DatasetError

PAD, SOD, EOD, NIL = "<pad>", "SOD", "EOD", "NIL"
FEATURE_FPS = 25  # frame rate of the encoder's input: 40 ms, finer than the beat-level events steps follow
N_CHANNELS = 16  # 12 chroma + beat + onset + downbeat RNN (beat, downbeat)
WINDOW_S = 10.0  # the paper's music window around each step


def sod(dance_type: str) -> str:
    """The start-of-dance token of a dance type.

    One SOD per type, so that the first decision knows the type: with a single SOD,
    Waltzes inherit how Cha-cha and Rumba dances open.
    """
    return f"{SOD}-{dance_type}"


@dataclass
class Vocabulary:
    """Tokens with their index, dance type (None: usable in any dance) and beats when generated."""

    tokens: list[str]
    dance_type: dict[str, str | None]
    beats: dict[str, int]  # beats a token advances the music by when generated

    @cached_property
    def index(self) -> dict[str, int]:
        # asked for at every decoding step of every candidate: build it once (the tokens never change)
        return {t: i for i, t in enumerate(self.tokens)}

    def __len__(self) -> int:
        return len(self.tokens)

    def allowed(self, dance_type: str) -> np.ndarray:
        """(V,) bool: tokens a dance of this type may generate: its CAUs, shared tokens (NIL waits, no-motion
        tokens) and EOD; never PAD or a SOD."""
        return np.array(
            [t != PAD and not t.startswith(SOD) and self.dance_type.get(t) in (None, dance_type) for t in self.tokens]
        )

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


@dataclass(kw_only=True)
class Dance:
    """One current dance as the models see it."""

    name: str
    choreography_id: str
    revision: int
    track_id: str
    dance_type: str
    caus: list[str]  # the steps' CAUs, in order
    n_beats: list[int]  # (n_steps,) beats of each step
    start_beat: int | None  # grid beat of the first step; None when the track has no grid (no music)
    start_s: float
    status: str = "approved"
    annotator: str = ""  # who wrote the revision: for an approved one, the reviewer who approved it
    session_id: str | None = None  # the session (or origin) that wrote it; None before accounts

    def lineage(self) -> dict:
        """What a run records of a dance it trained on: with ``approved_by``, the account (or name, in a dataset
        without accounts) that approved the revision, and the session it approved in."""
        return {
            "name": self.name,
            "choreography_id": self.choreography_id,
            "revision": self.revision,
            "track_id": self.track_id,
            "status": self.status,
            "annotator": self.annotator,
            "approved_by": self.annotator if self.status == "approved" else None,
            "session_id": self.session_id,
        }

    @property
    def has_music(self) -> bool:
        return self.start_beat is not None

    @property
    def total_beats(self) -> int:
        return int(sum(self.n_beats))

    def step_beats(self) -> np.ndarray:
        """(n_steps + 1,) grid beat of each step and of the EOD after the last (dance beats when there is no grid)."""
        return (self.start_beat or 0) + np.concatenate([[0], np.cumsum(self.n_beats)]).astype(np.int64)

    def with_waits(self) -> list[str]:
        """The paper's sequence as scored by BLEU: a NIL per grid beat before the start, then the CAUs."""
        return [NIL] * (self.start_beat or 0) + list(self.caus)

    def steps_only(self) -> list[str]:
        return [c for c in self.caus if c != NIL]


INCLUDE_CHOICES = ("submitted", "drafts", "model")
MODEL_ANNOTATOR_PREFIX = "model:"  # drafts written by `choreo predict --into` carry this annotator


def is_model_annotator(name: str) -> bool:
    return str(name).strip().lower().startswith(MODEL_ANNOTATOR_PREFIX)


def training_revisions(choreographies: pd.DataFrame, include: tuple[str, ...] = ()) -> pd.DataFrame:
    """Which revision of each dance trains: the one place that decides it.

    By default a dance trains with its latest *approved* revision written by a
    person: an unfinished draft, a dance sent back by a reviewer and a model's own
    draft (annotator ``model:...``) do not become targets, and where a dance has an
    approved revision and newer drafts, the approved one trains. ``include`` widens
    it, always for the dance's current revision: ``submitted`` (awaiting review),
    ``drafts`` (the current draft, e.g. the rework of an approved dance), ``model``
    (revisions by a model). A dance sent back after submission is a draft again.
    Returns the chosen rows of ``choreographies``.
    """
    bad = sorted(set(include) - set(INCLUDE_CHOICES))
    if bad:
        raise DatasetError(f"--include {', '.join(bad)}: choose from {', '.join(INCLUDE_CHOICES)}")
    if choreographies.empty:
        return choreographies
    statuses = (
        {"approved"}
        | ({"submitted"} if "submitted" in include else set())
        | ({"draft"} if "drafts" in include else set())
    )
    ch = choreographies
    by_ok = ("model" in include) | ~ch["annotator"].astype(str).map(is_model_annotator).to_numpy(bool)
    current = ch.index.isin(latest_index(ch))
    takes_current = current & ch["status"].astype(str).isin(statuses).to_numpy(bool) & by_ok
    approved = ch[(ch["status"].astype(str) == "approved").to_numpy(bool) & by_ok]
    fallback = latest(approved)  # a dance whose current revision does not train: its last approved one
    chosen = pd.concat(
        [ch[takes_current], fallback[~fallback["choreography_id"].isin(ch.loc[takes_current, "choreography_id"])]]
    )
    return chosen.sort_values(["choreography_id"]).reset_index(drop=True)


def current_dances(
    ds: Dataset, music_tracks: set[str] | None = None, include: tuple[str, ...] | None = None
) -> list[Dance]:
    """Dances with at least one step; ``start_beat`` is set where the track is in ``music_tracks``.

    ``include`` None: the current revision of every dance (what is scored and shown);
    otherwise the revisions :func:`training_revisions` chooses with those extras.
    """
    t = ds.read_tables(["choreographies", "steps"])
    ch = latest(t["choreographies"]) if include is None else training_revisions(t["choreographies"], include)
    steps = (
        t["steps"]
        .merge(ch[["choreography_id", "revision"]], on=["choreography_id", "revision"])
        .sort_values(["choreography_id", "position"])
    )
    by_cid = {cid: g for cid, g in steps.groupby("choreography_id", sort=False)}
    grids: dict[str, np.ndarray] = {}
    out = []
    for r in ch.sort_values("name").itertuples():
        g = by_cid.get(r.choreography_id)
        if g is None or g.empty:
            continue
        caus, beats = [str(c) for c in g["cau"]], [int(n) for n in g["n_beats"]]
        lead = 0
        while (
            lead < len(caus) - 1 and caus[lead] == NIL
        ):  # waits that open a dance are its start, as the release writes it
            lead += 1
        start = None
        if music_tracks is not None and r.track_id in music_tracks:
            if r.track_id not in grids:
                grids[r.track_id] = load_grid(ds, str(r.track_id))[1].times_s
            start = align_dance(float(r.start_s), None, int(g["n_beats"].sum()), grids[r.track_id]).nearest_beat + sum(
                beats[:lead]
            )
        out.append(
            Dance(
                name=str(r.name),
                choreography_id=str(r.choreography_id),
                revision=int(r.revision),
                track_id=str(r.track_id),
                dance_type=str(r.dance_type),
                caus=caus[lead:],
                n_beats=beats[lead:],
                start_beat=start,
                start_s=float(r.start_s),
                status=str(r.status),
                annotator=str(r.annotator),
                session_id=None if pd.isna(r.session_id) else str(r.session_id),
            )
        )
    return out


@dataclass
class TrackMusic:
    """What the models need of a track: its beat grid with bar positions, and frame features."""

    track_id: str
    grid_s: np.ndarray  # (n_beats,) [s]
    beat_in_bar: np.ndarray  # (n_beats,) 1..beats_per_bar, 0 where unknown
    beats_per_bar: int
    features: np.ndarray  # (N_CHANNELS, n_frames) float32 at FEATURE_FPS

    def beat_time(self, b: int) -> float:
        """Time of grid beat ``b`` [s]; beyond the grid, at the median period."""
        if 0 <= b < len(self.grid_s):  # the common case, without the median
            return float(self.grid_s[b])
        return float(grid_beat_times(self.grid_s, np.array([b]))[0])

    def beat_times(self, beats: np.ndarray) -> np.ndarray:
        return grid_beat_times(self.grid_s, np.asarray(beats, dtype=np.int64)).astype(np.float64)

    def bar_position(self, b: int) -> int:
        """0..beats_per_bar-1 for grid beat ``b`` (0 = downbeat); extrapolated past the grid's end."""
        n = len(self.beat_in_bar)
        if n == 0 or self.beat_in_bar.min() < 1:
            return int(b) % self.beats_per_bar
        if b < n:
            return int(self.beat_in_bar[b] - 1) % self.beats_per_bar
        return int(self.beat_in_bar[-1] - 1 + b - n + 1) % self.beats_per_bar

    @property
    def duration_s(self) -> float:
        return self.features.shape[1] / FEATURE_FPS

    def beats_in_music(self) -> int:
        """Grid beats that start inside the music: the detected ones, then beats at the median period up to the music's
        end. The tracker can lose the beat long before the music stops (T-7 of the release: detected beats end at
        97 s of 260 s, the expert dances to 253 s), and a dance's end may lie there."""
        n = len(self.grid_s)
        if n < 2:
            return n
        period = float(np.median(np.diff(self.grid_s)))
        return n + max(0, int(np.floor((self.duration_s - float(self.grid_s[-1])) / period)))


def frame_features(beat: np.ndarray, onset: np.ndarray, downbeat: np.ndarray, chroma: np.ndarray) -> np.ndarray:
    """(N_CHANNELS, n) at FEATURE_FPS from activations at ACT_FPS (n_act,), (n_act, 2) and chroma (n_chroma, 12) at
    CHROMA_FPS."""
    step = ACT_FPS // FEATURE_FPS
    n = len(beat) // step
    act = np.concatenate([beat[:, None], onset[:, None], downbeat], axis=1)[: n * step]  # (n*step, 4)
    act = act.reshape(n, step, 4).mean(axis=1)  # (n, 4)
    ci = np.minimum((np.arange(n) * CHROMA_FPS / FEATURE_FPS).astype(int), max(len(chroma) - 1, 0))
    ch = chroma[ci] if len(chroma) else np.zeros((n, 12), np.float32)  # (n, 12)
    return np.concatenate([ch, act], axis=1).T.astype(np.float32)  # (16, n)


def track_music(ds: Dataset, track_id: str) -> TrackMusic:
    act = load_activations(ds, track_id)  # raises a clear DatasetError when features are missing
    _, grid = load_grid(ds, track_id)
    bpb = grid.beats_per_bar or DEFAULT_BEATS_PER_BAR.get(track_id.split("-")[0], 4)
    return TrackMusic(
        track_id, grid.times_s, grid.beat_in_bar, bpb, frame_features(act.beat, act.onset, act.downbeat, act.chroma)
    )


def tracks_with_features(ds: Dataset) -> set[str]:
    t = ds.read_tables(["tracks", "features"])
    have = set(t["features"]["audio_sha256"])
    return {str(r.track_id) for r in t["tracks"].itertuples() if isinstance(r.sha256, str) and r.sha256 in have}


def load_corpus(
    ds: Dataset, vocab: Vocabulary | None = None, include: tuple[str, ...] | None = None
) -> tuple[list[Dance], dict[str, TrackMusic], list[str]]:
    """The dances (see :func:`current_dances` for ``include``), the music of the tracks that have features,
    and the dances left out with why."""
    have = tracks_with_features(ds)
    dances = current_dances(ds, have, include)
    music = {tid: track_music(ds, tid) for tid in sorted({d.track_id for d in dances if d.has_music})}
    skipped, out = [], []
    for d in dances:
        if vocab is not None:
            unknown = sorted(set(d.caus) - set(vocab.tokens))
            if unknown:
                skipped.append(f"{d.name}: tokens {unknown} are not in the model's vocabulary")
                continue
        if not d.has_music:
            skipped.append(f"{d.name}: track {d.track_id} has no features (its steps still train the decoder)")
        out.append(d)
    if not out:
        what = (
            ""
            if include is None
            else " (approved by a person" + (f", or {', '.join(include)}" if include else "") + ")"
        )
        raise DatasetError(f"{ds.root}: no dance{what} with steps to learn from")
    return out, music, skipped


@dataclass
class Split:
    """Tracks of each side; saved with every run. Dances without music always train."""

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


def fold_assignment(track_types: dict[str, str], n_folds: int, seed: int) -> dict[str, int]:
    """Track -> fold, stratified by dance type (each type's tracks dealt round the folds in a seeded order).

    Stratifying keeps every dance type in every fold's test and training sides, so a
    per-type score exists for each fold.
    """
    rng = np.random.default_rng(seed)
    out: dict[str, int] = {}
    offset = 0
    for dt in sorted(set(track_types.values())):
        ids = sorted(t for t, d in track_types.items() if d == dt)
        for i, t in enumerate(rng.permutation(ids)):
            out[str(t)] = (offset + i) % n_folds
        offset += len(ids)
    return out


def split_tracks(
    track_types: dict[str, str],
    seed: int,
    n_test: int = 5,
    n_folds: int | None = None,
    fold: int | None = None,
    valid_share: float = 0.15,
) -> Split:
    """Held-out tracks by seed (``n_test`` of them, or fold ``fold`` of ``n_folds``), the rest train/valid.

    ``track_types`` maps each track with music to its dance type. The validation
    tracks (early stopping, the learning-rate schedule) come from the training side only.
    """
    ids = sorted(track_types)
    rng = np.random.default_rng(seed)
    if n_folds:
        if not 0 <= (fold or 0) < n_folds:
            raise ValueError(f"fold {fold} is outside 0..{n_folds - 1}")
        folds = fold_assignment(track_types, n_folds, seed)
        test = sorted(t for t in ids if folds[t] == (fold or 0))
    else:
        test = sorted(rng.permutation(ids)[:n_test].tolist()) if n_test else []
    rest = [x for x in rng.permutation(ids).tolist() if x not in test]
    n_valid = max(1, int(round(valid_share * len(rest)))) if len(rest) > 2 else 0
    valid, train = sorted(rest[:n_valid]), sorted(rest[n_valid:])
    if not train:
        raise ValueError(f"{len(ids)} tracks are too few to split into train, validation and test")
    return Split(train, valid, test, seed, fold, n_folds)
