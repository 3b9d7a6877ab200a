"""ELAN annotation files (.eaf), read and written with pympi-ling.

A dance becomes two tiers beside its linked media: ``CAU steps`` (one annotation per step,
its CAU as the value, from its first beat to the beat after its last) and ``beats`` (one
annotation per grid beat, from the beat to the next, its position in the bar as the value).
ELAN counts milliseconds, so times are rounded to 1 ms; read back, step boundaries snap to
the nearest beats (see :mod:`choreo.dataset.exchange.segments`) and beats keep their millisecond.
The tiers' ANNOTATOR attribute carries who wrote them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from pympi.Elan import Eaf, to_eaf

from choreo.dataset.exchange.segments import Segment
from choreo.dataset.store import DatasetError, atomic_output, open_regular

STEPS_TIER = "CAU steps"
BEATS_TIER = "beats"
MAX_EAF_BYTES = 64 << 20
MIME = {".mp3": "audio/mpeg", ".wav": "audio/x-wav", ".flac": "audio/flac", ".ogg": "audio/ogg"}


@dataclass(frozen=True)
class EafContent:
    steps: list[Segment]
    beats: list[Segment]
    annotator: str | None  # the steps tier's ANNOTATOR attribute
    media: list[str]  # linked media URLs


def _ms(x: float) -> int:
    return int(round(x * 1000.0))


def write_eaf(
    path: Path, steps: Sequence[Segment], beats: Sequence[Segment], media: Path | None, annotator: str
) -> None:
    """Write an .eaf with the steps and beats tiers; ``media`` (the track's audio) is linked by absolute and relative
    path."""
    eaf = Eaf(author="choreo-toolkit")
    if media is not None:
        rel = os.path.relpath(media, Path(path).resolve().parent)
        eaf.add_linked_file(media.resolve().as_uri(), relpath=rel, mimetype=MIME.get(media.suffix.lower(), "audio/*"))
    eaf.add_tier(STEPS_TIER, ann=annotator)
    eaf.add_tier(BEATS_TIER, ann=annotator)
    eaf.remove_tier("default")
    for s in steps:
        eaf.add_annotation(STEPS_TIER, _ms(s.start_s), _ms(s.end_s), s.label)
    for i, b in enumerate(beats):
        end = (
            beats[i + 1].start_s if i + 1 < len(beats) else b.start_s + (b.start_s - beats[i - 1].start_s if i else 0.5)
        )
        eaf.add_annotation(BEATS_TIER, _ms(b.start_s), _ms(end), b.label)
    with atomic_output(Path(path), suffix=".tmp.eaf") as tmp:
        tmp.unlink()  # pympi moves a file already there aside, to NAME.bak, before it writes: leave it none
        to_eaf(str(tmp), eaf, pretty=True)


def read_eaf(path: Path) -> EafContent:
    """The steps and beats tiers of an .eaf (either may be absent: an empty list)."""
    with open_regular(Path(path), MAX_EAF_BYTES, "ELAN file") as fh:
        head = fh.read(MAX_EAF_BYTES)
    if b"<!ENTITY" in head:
        raise DatasetError(f"{path}: XML entity declarations are not accepted in an ELAN file")
    try:
        eaf = Eaf(str(path))
    except Exception as exc:  # pympi raises a bare Exception for a file that is not XML, ET's errors for bad XML
        raise DatasetError(f"{path}: not a readable ELAN file ({str(exc)[:200]})") from None
    tiers = eaf.get_tier_names()
    if STEPS_TIER not in tiers and BEATS_TIER not in tiers:
        raise DatasetError(f"{path}: no tier named {STEPS_TIER!r} or {BEATS_TIER!r} (tiers: {sorted(tiers)})")

    def tier(name: str) -> list[Segment]:
        if name not in tiers:
            return []
        data = sorted(eaf.get_annotation_data_for_tier(name))
        return [Segment(a[0] / 1000.0, a[1] / 1000.0, str(a[2]).strip()) for a in data]

    ann = eaf.tiers[STEPS_TIER][2].get("ANNOTATOR") if STEPS_TIER in tiers else None
    media = [m.get("MEDIA_URL", "") for m in eaf.media_descriptors]
    return EafContent(
        tier(STEPS_TIER), [Segment(b.start_s, b.start_s, b.label) for b in tier(BEATS_TIER)], ann or None, media
    )
