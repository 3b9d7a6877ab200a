"""ELAN annotation files (.eaf), written with pympi-ling and read with defusedxml.

A dance becomes two tiers beside its linked media: ``CAU steps`` (one annotation per step,
its CAU as the value, from its first beat to the beat after its last) and ``beats`` (one
annotation per grid beat, from the beat to the next, its position in the bar as the value).
ELAN counts milliseconds, so times are rounded to 1 ms; read back, step boundaries snap to
the nearest beats (see :mod:`choreo.dataset.exchange.segments`) and beats keep their millisecond.
The tiers' ANNOTATOR attribute carries who wrote them.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from pympi.Elan import Eaf, to_eaf  # writing only: reading goes through defusedxml

from choreo.dataset.exchange.checks import MAX_EXCHANGE_BYTES, count, short
from choreo.dataset.exchange.labels import parse_xml
from choreo.dataset.exchange.segments import Segment
from choreo.dataset.store import DatasetError, atomic_output, open_regular

STEPS_TIER = "CAU steps"
BEATS_TIER = "beats"
MAX_EAF_BYTES = MAX_EXCHANGE_BYTES
_MS = re.compile(r"[0-9]{1,12}")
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
    """The steps and beats tiers of an .eaf (either may be absent: an empty list).

    Parsed with defusedxml from the file's bytes, whatever their encoding: entity declarations and external
    references are refused. Only time-aligned annotations are read; a time slot without a time is refused."""
    with open_regular(Path(path), MAX_EAF_BYTES, "ELAN file") as fh:
        data = fh.read(MAX_EAF_BYTES + 1)
    if len(data) > MAX_EAF_BYTES:
        raise DatasetError(f"{path}: over the limit of {MAX_EAF_BYTES} bytes for an ELAN file")
    root = parse_xml(data, str(path), "an ELAN file")
    if root.tag != "ANNOTATION_DOCUMENT":
        raise DatasetError(f"{path}: not an ELAN file (its root element is {short(root.tag)})")
    slots: dict[str, str] = {}
    for ts in root.iterfind("./TIME_ORDER/TIME_SLOT"):
        slots[ts.get("TIME_SLOT_ID") or ""] = (ts.get("TIME_VALUE") or "").strip()
        count(len(slots), str(path), "time slots")
    tiers = {t.get("TIER_ID") or "": t for t in root.iterfind("./TIER")}
    if STEPS_TIER not in tiers and BEATS_TIER not in tiers:
        names = sorted(short(n, 30) for n in tiers)
        raise DatasetError(f"{path}: no tier named {STEPS_TIER!r} or {BEATS_TIER!r} (tiers: {', '.join(names[:10])})")

    def ms(slot: str | None, where: str) -> int:
        v = slots.get(slot or "")
        if v is None or not _MS.fullmatch(v):
            raise DatasetError(f"{where}: time slot {short(slot)} has no time in whole milliseconds ({short(v)})")
        return int(v)

    def tier(name: str) -> list[Segment]:
        if name not in tiers:
            return []
        if tiers[name].find("./ANNOTATION/REF_ANNOTATION") is not None:
            raise DatasetError(f"{path}: tier {name!r} refers to another tier; export it as a time-aligned tier")
        out = []
        for n, a in enumerate(tiers[name].iterfind("./ANNOTATION/ALIGNABLE_ANNOTATION"), 1):
            count(n, str(path), "annotations")
            where = f"{path}: tier {name!r} annotation {n}"
            start, end = ms(a.get("TIME_SLOT_REF1"), where), ms(a.get("TIME_SLOT_REF2"), where)
            out.append((start, end, (a.findtext("ANNOTATION_VALUE") or "").strip()))
        return [Segment(a / 1000.0, b / 1000.0, v) for a, b, v in sorted(out)]

    ann = tiers[STEPS_TIER].get("ANNOTATOR") if STEPS_TIER in tiers else None
    media = [m.get("MEDIA_URL", "") for m in root.iterfind("./HEADER/MEDIA_DESCRIPTOR")]
    return EafContent(
        tier(STEPS_TIER), [Segment(b.start_s, b.start_s, b.label) for b in tier(BEATS_TIER)], ann or None, media
    )
