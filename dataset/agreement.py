"""How far annotators agree when several have choreographed the same track.

Two measures per pair of dances of one track by different annotators (the
current revision of each):

BLEU
    sacrebleu's BLEU between their CAU sequences, one token per step (``NIL``
    waits included), ``tokenize="none"`` so that ``W-1-3`` stays one token, and
    ``effective_order`` so that short dances are not scored 0 for lacking
    4-grams. BLEU is not symmetric (the brevity penalty looks at the
    reference), so a pair scores the mean of both directions. Scale 0..100.

Beat agreement
    The share of beats where both dances place the same CAU: each dance is laid
    out beat by beat (a step of n beats covers n beats), the two are lined up by
    their grid beat when both are aligned to a grid (``grid_offset_beat``) and by
    dance beat 0 otherwise, and the matches are counted over the beats either
    dance covers. Scale 0..1.

Per dance: the mean over the pairs it is in. Over the dataset: corpus BLEU over
every pair in both directions, and the pooled beat share (all matches over all
covered beats). Every report carries the settings that produced it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from choreo.dataset.annotation import creators
from choreo.dataset.choreography import latest

MODEL_PREFIX = "model:"  # annotators of machine-made drafts (e.g. 'model:choreonet')


@dataclass(frozen=True, kw_only=True)
class PairAgreement:
    track_id: str
    dance_a: str
    dance_b: str
    annotator_a: str
    annotator_b: str
    bleu: float  # 0..100, mean of both directions
    beat_share: float  # 0..1
    matching_beats: int
    covered_beats: int
    aligned_by: str  # 'grid' or 'dance beat 0'


@dataclass(frozen=True)
class DanceAgreement:
    dance: str
    track_id: str
    annotator: str
    pairs: int
    bleu: float
    beat_share: float


@dataclass(frozen=True)
class AgreementReport:
    pairs: tuple[PairAgreement, ...]
    dances: tuple[DanceAgreement, ...]
    corpus_bleu: float | None  # None without pairs
    beat_share: float | None
    tracks_compared: int
    signature: str

    def as_dict(self) -> dict:
        return {
            "signature": self.signature,
            "tracks_compared": self.tracks_compared,
            "corpus_bleu": self.corpus_bleu,
            "beat_share": self.beat_share,
            "pairs": [asdict(p) for p in self.pairs],
            "dances": [asdict(d) for d in self.dances],
        }

    def as_text(self) -> str:
        if not self.pairs:
            return f"no track has dances by two annotators; nothing to compare ({self.signature})"
        lines = [f"{'track':14} {'dance A':24} {'dance B':24} {'BLEU':>6} {'beats':>6}"]
        for p in self.pairs:
            lines.append(
                f"{p.track_id:14} {p.dance_a + ' (' + p.annotator_a + ')':24} "
                f"{p.dance_b + ' (' + p.annotator_b + ')':24} {p.bleu:6.1f} {p.beat_share:6.1%}"
            )
        lines.append(
            f"over {self.tracks_compared} tracks, {len(self.pairs)} pairs: corpus BLEU {self.corpus_bleu:.1f}, "
            f"same CAU on {self.beat_share:.1%} of beats ({self.signature})"
        )
        return "\n".join(lines)


def _bleu():
    from sacrebleu.metrics import BLEU

    return BLEU(tokenize="none", effective_order=True)


def signature() -> str:
    bleu = _bleu()
    bleu.sentence_score("x", ["x"])  # sacrebleu states the number of references only after a score
    return (
        f"{bleu.get_signature()}|pair=mean of both directions|tokens=steps incl. NIL"
        "|beats=grid-aligned else dance beat 0"
    )


def sequence_bleu(a: list[str], b: list[str]) -> float:
    """BLEU (0..100) between two CAU sequences, the mean of a-vs-b and b-vs-a."""
    if not a or not b:
        return 0.0
    bleu = _bleu()
    ta, tb = " ".join(a), " ".join(b)
    return 0.5 * (bleu.sentence_score(ta, [tb]).score + bleu.sentence_score(tb, [ta]).score)


def beat_labels(caus: list[str], n_beats: list[int]) -> list[str]:
    """One label per dance beat: the CAU occupying it."""
    out: list[str] = []
    for c, n in zip(caus, n_beats):
        if int(n) < 1:
            raise ValueError(f"step {c} lasts {n} beats; every step lasts at least 1 beat")
        out += [c] * int(n)
    return out


def beat_match(a: list[str], b: list[str], shift: int = 0) -> tuple[int, int]:
    """(matching beats, beats covered by either) when dance ``b`` starts ``shift`` beats after ``a``."""
    lo, hi = min(0, shift), max(len(a), shift + len(b))
    matches = covered = 0
    for k in range(lo, hi):
        x = a[k] if 0 <= k < len(a) else None
        y = b[k - shift] if 0 <= k - shift < len(b) else None
        if x is None and y is None:
            continue
        covered += 1
        matches += x is not None and x == y
    return matches, covered


def agreement(
    tables: dict[str, pd.DataFrame], track_ids: list[str] | None = None, include_models: bool = False
) -> AgreementReport:
    """Agreement over ``tables`` (``choreographies`` and ``steps``), optionally for some tracks only.

    Each dance is its newest revision, credited to its author (who wrote its first revision), not to whoever saved
    last: a reviewer's approval or a colleague's fix leaves the dance its author's.
    """
    ch = latest(tables["choreographies"]).copy()
    if len(ch):
        by = creators(tables["choreographies"])
        ch["annotator"] = [by.get(str(c), str(a)) for c, a in zip(ch["choreography_id"], ch["annotator"])]
    if not include_models and len(ch):
        ch = ch[~ch["annotator"].astype(str).str.startswith(MODEL_PREFIX)]
    if track_ids is not None:
        ch = ch[ch["track_id"].isin(track_ids)]
    steps = tables["steps"]
    grouped = {k: g.sort_values("position") for k, g in steps.groupby(["choreography_id", "revision"], sort=False)}
    seqs: dict[str, tuple[list[str], list[int]]] = {}
    for r in ch.itertuples():
        g = grouped.get((r.choreography_id, r.revision))
        seqs[r.choreography_id] = (
            ([], []) if g is None else (g["cau"].astype(str).tolist(), g["n_beats"].astype(int).tolist())
        )
    pairs: list[PairAgreement] = []
    hyps: list[str] = []
    refs: list[str] = []
    tracks = 0
    for tid, g in ch.sort_values("name").groupby("track_id", sort=True):
        rows = list(g.itertuples())
        found = False
        for i in range(len(rows)):
            for j in range(i + 1, len(rows)):
                a, b = rows[i], rows[j]
                if str(a.annotator) == str(b.annotator):
                    continue
                found = True
                ca, cb = seqs[a.choreography_id], seqs[b.choreography_id]
                if pd.notna(a.grid_offset_beat) and pd.notna(b.grid_offset_beat):
                    shift, how = int(b.grid_offset_beat) - int(a.grid_offset_beat), "grid"
                else:
                    shift, how = 0, "dance beat 0"
                m, c = beat_match(beat_labels(*ca), beat_labels(*cb), shift)
                pairs.append(
                    PairAgreement(
                        track_id=str(tid),
                        dance_a=str(a.name),
                        dance_b=str(b.name),
                        annotator_a=str(a.annotator),
                        annotator_b=str(b.annotator),
                        bleu=sequence_bleu(ca[0], cb[0]),
                        beat_share=m / c if c else 0.0,
                        matching_beats=m,
                        covered_beats=c,
                        aligned_by=how,
                    )
                )
                if ca[0] and cb[0]:
                    hyps += [" ".join(ca[0]), " ".join(cb[0])]
                    refs += [" ".join(cb[0]), " ".join(ca[0])]
        tracks += found
    dances: list[DanceAgreement] = []
    names = {str(r.name): r for r in ch.itertuples()}
    for name in sorted({p.dance_a for p in pairs} | {p.dance_b for p in pairs}):
        mine = [p for p in pairs if name in (p.dance_a, p.dance_b)]
        r = names[name]
        dances.append(
            DanceAgreement(
                name,
                str(r.track_id),
                str(r.annotator),
                len(mine),
                float(np.mean([p.bleu for p in mine])),
                float(np.mean([p.beat_share for p in mine])),
            )
        )
    corpus = None
    if hyps:
        from sacrebleu.metrics import BLEU

        corpus = float(BLEU(tokenize="none").corpus_score(hyps, [refs]).score)
    elif pairs:
        corpus = 0.0
    pooled_c = sum(p.covered_beats for p in pairs)
    share = sum(p.matching_beats for p in pairs) / pooled_c if pooled_c else (0.0 if pairs else None)
    return AgreementReport(tuple(pairs), tuple(dances), corpus, share, tracks, signature())
