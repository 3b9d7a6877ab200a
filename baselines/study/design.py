"""The records of a study, the paper's three scales, blinding and the order each rater sees (pure).

Blinding: a trial's id (``t01``, ``t02``, ...) and its video's name say nothing of its system: the
trials are numbered in an order shuffled with the study's seed, and within a song the systems carry
letters (``A``, ``B``, ...) in a shuffled order. Only ``study.json`` links a trial to its system;
the rating page never shows that file's ``system`` fields.

Order: each rater sees the songs in an order drawn from the study's seed and the rater's name
(:func:`rater_seed`), and within a song its trials in a second drawn order; the order is written
into the rater's session when they give consent, so a resumed session shows the same order.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

SCORE_MIN, SCORE_MAX = 0, 5  # the paper: "rate the following factors from 0 to 5"
REFERENCE = "expert"  # the hidden reference: the annotated dance of the song
ANCHOR = "anchor"  # the low anchor: random CAUs of the song's dance type


@dataclass(frozen=True, kw_only=True)
class Scale:
    name: str  # the key in ratings: matchness, naturalness, multimodality
    label: str  # the paper's column heading in Table 1
    question: str  # what the rater is asked, in the paper's words (Section 4)


# Section 4 of the paper: "Participants are required to rate the following factors from 0 to 5: (1) the matchness
# between dance and music, (2) the naturalness of the dance motions, (3) the multimodality of the dances."
SCALES = (
    Scale(name="matchness", label="Music Matchness", question="the matchness between dance and music"),
    Scale(name="naturalness", label="Motion Naturalness", question="the naturalness of the dance motions"),
    Scale(name="multimodality", label="Motion Multimodality", question="the multimodality of the dances"),
)
SCALE_NAMES = tuple(s.name for s in SCALES)

# The paper's Table 1, user-study columns (17 participants; no intervals, order or blinding reported).
PAPER_TABLE1 = {
    "Music2Quater": {"matchness": 2.47, "naturalness": 2.31, "multimodality": 2.09},
    "ChoreoNet Non-recurrent": {"matchness": 3.78, "naturalness": 4.05, "multimodality": 3.80},
    "ChoreoNet": {"matchness": 3.88, "naturalness": 3.94, "multimodality": 3.82},
}
PAPER_RATERS = 17


@dataclass(frozen=True, kw_only=True)
class System:
    system: str  # the name in the report (never shown to raters)
    kind: str  # expert, anchor, cau_run, music2quater
    run: str | None = None  # the CAU run folder (kind cau_run)
    motion_run: str | None = None  # the inpainting run filling the junctions; None: linear blending


@dataclass(frozen=True, kw_only=True)
class Song:
    song: str  # the dataset's track id
    title: str
    dance_type: str
    duration_s: float


@dataclass(frozen=True, kw_only=True)
class Trial:
    trial: str  # t01, t02, ...: blinded
    song: str
    system: str
    blind: str  # the letter the rater sees within the song: A, B, ...
    video: str  # relative to the study folder
    n_steps: int
    motion_share: float  # share of the song during which clips move the dancer (0-1)
    notes: tuple[str, ...] = ()  # why part of the dance has no motion


@dataclass(frozen=True, kw_only=True)
class Study:
    name: str
    created_at: str  # UTC, ISO 8601
    dataset: str  # the dataset folder the dances came from
    dataset_revision: int
    seed: int
    systems: tuple[System, ...]
    songs: tuple[Song, ...]
    trials: tuple[Trial, ...]
    render: dict = field(default_factory=dict)  # frame rate, size, transitions: how the videos were made
    reference: str = REFERENCE
    anchor: str | None = ANCHOR

    def trial(self, trial_id: str) -> Trial:
        for t in self.trials:
            if t.trial == trial_id:
                return t
        raise KeyError(trial_id)

    def trials_of(self, song: str) -> list[Trial]:
        return sorted((t for t in self.trials if t.song == song), key=lambda t: t.blind)


def blinded_trials(songs: list[str], systems: list[str], seed: int) -> list[tuple[str, str, str, str]]:
    """``(trial id, song, system, letter)`` for every song and system: ids numbered in a shuffled order, letters
    shuffled within each song (see the module docstring)."""
    rng = np.random.default_rng(seed)
    pairs = [(song, system) for song in songs for system in systems]
    letters: dict[tuple[str, str], str] = {}
    for song in songs:
        for i, k in enumerate(rng.permutation(len(systems))):
            letters[(song, systems[int(k)])] = chr(ord("A") + i)
    width = max(2, len(str(len(pairs))))
    order = rng.permutation(len(pairs))
    return [
        (f"t{n + 1:0{width}d}", pairs[int(k)][0], pairs[int(k)][1], letters[pairs[int(k)]]) for n, k in enumerate(order)
    ]


def rater_seed(study_seed: int, rater: str) -> int:
    """A seed for the rater's order: the study's seed and the rater's name, the same in every process."""
    digest = hashlib.sha256(f"{study_seed}:{rater}".encode()).digest()
    return int.from_bytes(digest[:8], "big")


def rater_order(study: Study, seed: int) -> list[str]:
    """The trial ids in the order a rater sees them: songs shuffled, then each song's trials shuffled."""
    rng = np.random.default_rng(seed)
    songs = [s.song for s in study.songs]
    out: list[str] = []
    for k in rng.permutation(len(songs)):
        trials = study.trials_of(songs[int(k)])
        out += [trials[int(j)].trial for j in rng.permutation(len(trials))]
    return out


def song_order(study: Study, order: list[str]) -> list[str]:
    """The songs in the order a rater meets them, from the rater's trial order."""
    seen: list[str] = []
    for t in order:
        song = study.trial(t).song
        if song not in seen:
            seen.append(song)
    return seen


@dataclass(frozen=True, kw_only=True)
class Rating:
    rater: str
    trial: str
    scale: str  # one of SCALE_NAMES
    score: int  # SCORE_MIN..SCORE_MAX
    at: str = ""  # UTC time it was given, ISO 8601
    source: str = "page"  # page, or the CSV file it was imported from

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.rater, self.trial, self.scale)


@dataclass(frozen=True, kw_only=True)
class Session:
    rater: str
    consent_at: str  # UTC time consent was given
    seed: int  # the seed of the order (rater_seed)
    order: tuple[str, ...]  # trial ids in the order shown


def rating_problem(study: Study, r: Rating) -> str | None:
    """What makes ``r`` unusable for ``study`` (an unknown trial or scale, a score outside the range), or None."""
    if not r.rater.strip():
        return "the rater's name is empty"
    if r.trial not in {t.trial for t in study.trials}:
        return f"trial {r.trial!r} is not a trial of the study ({len(study.trials)} trials: {study.trials[0].trial}...)"
    if r.scale not in SCALE_NAMES:
        return f"scale {r.scale!r} is not one of {', '.join(SCALE_NAMES)}"
    if isinstance(r.score, bool) or not isinstance(r.score, int) or not SCORE_MIN <= r.score <= SCORE_MAX:
        return f"score {r.score!r} is not a whole number from {SCORE_MIN} to {SCORE_MAX}"
    return None
