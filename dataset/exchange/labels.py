"""Label tracks: Audacity label files (.txt) and Sonic Visualiser layers (.csv and .svl).

Audacity
    One label per line, ``start<TAB>end<TAB>text`` in seconds; a point label has start = end.
    Lines starting with a backslash (spectral selections) are skipped.
Sonic Visualiser CSV layers
    Time instants as ``time,label``; regions as ``time,value,duration,label`` (value is the
    step's position; Sonic Visualiser needs one). Times in seconds.
Sonic Visualiser .svl
    An XML layer: a sparse model at a sample rate with ``<point frame=... label=...>`` for
    instants and ``frame``, ``value``, ``duration`` for regions (frames are samples).

Parsers take text and the name of its source (for messages) and return segments; writers return text.
"""

from __future__ import annotations

import csv
import io
import math
import xml.etree.ElementTree as ET
from typing import Sequence
from xml.sax.saxutils import quoteattr

from choreo.dataset.exchange.segments import Segment
from choreo.dataset.store import DatasetError

SVL_RATE_HZ = 44100  # the frame rate of written .svl files; any rate is read


def _num(text: str, source: str, line: int, what: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise DatasetError(f"{source}: line {line}: {what} {text!r} is not a number of seconds") from None
    if not math.isfinite(x) or x < 0:
        raise DatasetError(f"{source}: line {line}: {what} {text!r} must be a finite, non-negative time")
    return x


def write_audacity(segments: Sequence[Segment]) -> str:
    return "".join(f"{s.start_s:.6f}\t{s.end_s:.6f}\t{s.label}\n" for s in segments)


def read_audacity(text: str, source: str) -> list[Segment]:
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.startswith("\\"):
            continue
        parts = line.split("\t")
        if len(parts) < 2:
            raise DatasetError(f"{source}: line {n}: expected 'start<TAB>end<TAB>label', got {line[:60]!r}")
        start, end = _num(parts[0], source, n, "start"), _num(parts[1], source, n, "end")
        if end < start:
            raise DatasetError(f"{source}: line {n}: ends at {end} s before it starts at {start} s")
        out.append(Segment(start, end, parts[2].strip() if len(parts) > 2 else ""))
    return out


def write_sv_csv(segments: Sequence[Segment]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    regions = any(s.end_s > s.start_s for s in segments)
    for i, s in enumerate(segments):
        w.writerow(
            [f"{s.start_s:.6f}", i, f"{s.end_s - s.start_s:.6f}", s.label] if regions else [f"{s.start_s:.6f}", s.label]
        )
    return buf.getvalue()


def read_sv_csv(text: str, source: str) -> list[Segment]:
    out = []
    for n, row in enumerate(csv.reader(io.StringIO(text)), 1):
        if not row or not "".join(row).strip():
            continue
        if n == 1 and row[0].strip().lower() in ("time", "start", "frame"):
            continue  # a header line
        start = _num(row[0], source, n, "time")
        if len(row) >= 4:  # region: time, value, duration, label
            out.append(Segment(start, start + _num(row[2], source, n, "duration"), row[3].strip()))
        elif len(row) == 3:  # time, value, label (a time-value layer): an instant
            out.append(Segment(start, start, row[2].strip()))
        else:
            out.append(Segment(start, start, row[1].strip() if len(row) > 1 else ""))
    return out


def write_svl(segments: Sequence[Segment], name: str) -> str:
    regions = any(s.end_s > s.start_s for s in segments)
    end = max((s.end_s for s in segments), default=0.0)
    fr = lambda x: int(round(x * SVL_RATE_HZ))  # noqa: E731
    dims = 3 if regions else 1
    model = (
        f'    <model id="1" name={quoteattr(name)} sampleRate="{SVL_RATE_HZ}" start="0" end="{fr(end)}" type="sparse" '
        f'dimensions="{dims}" resolution="1" notifyOnAdd="true" dataset="0"'
        + (
            ' subtype="region" valueQuantization="0" minimum="0" maximum="{}" units=""'.format(
                max(len(segments) - 1, 0)
            )
            if regions
            else ""
        )
        + " />"
    )
    points = [
        (
            f'      <point frame="{fr(s.start_s)}" value="{i}" duration="{fr(s.end_s) - fr(s.start_s)}" '
            f"label={quoteattr(s.label)} />"
            if regions
            else f'      <point frame="{fr(s.start_s)}" label={quoteattr(s.label)} />'
        )
        for i, s in enumerate(segments)
    ]
    layer = "regions" if regions else "timeinstants"
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            "<!DOCTYPE sonic-visualiser>",
            "<sv>",
            "  <data>",
            model,
            f'    <dataset id="0" dimensions="{dims}">',
            *points,
            "    </dataset>",
            "  </data>",
            "  <display>",
            f'    <layer id="2" type="{layer}" name={quoteattr(name)} model="1" />',
            "  </display>",
            "</sv>",
            "",
        ]
    )


def read_svl(text: str, source: str) -> list[Segment]:
    if "<!ENTITY" in text:  # a layer file has no entities; refusing them keeps entity expansion out
        raise DatasetError(f"{source}: XML entity declarations are not accepted in a Sonic Visualiser layer")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise DatasetError(f"{source}: not a readable XML file ({exc})") from None
    model = root.find("./data/model")
    ds_el = root.find("./data/dataset")
    if model is None or ds_el is None:
        raise DatasetError(f"{source}: no <model> and <dataset> under <sv><data>: not a Sonic Visualiser layer (.svl)")
    try:
        rate = float(model.get("sampleRate", ""))
    except ValueError:
        rate = float("nan")
    if not math.isfinite(rate) or rate <= 0:
        raise DatasetError(f"{source}: the model's sampleRate {model.get('sampleRate')!r} is not a positive number")
    out = []
    for n, p in enumerate(ds_el.iter("point"), 1):
        try:
            frame = int(p.get("frame", ""))
            dur = int(p.get("duration", "0"))
        except ValueError:
            raise DatasetError(
                f"{source}: point {n}: frame {p.get('frame')!r} or duration {p.get('duration')!r} is not a whole number"
            ) from None
        if frame < 0 or dur < 0:
            raise DatasetError(f"{source}: point {n}: negative frame or duration")
        out.append(Segment(frame / rate, (frame + dur) / rate, (p.get("label") or "").strip()))
    return out


FORMATS = {
    ".txt": (read_audacity, lambda segs, name: write_audacity(segs)),
    ".csv": (read_sv_csv, lambda segs, name: write_sv_csv(segs)),
    ".svl": (read_svl, write_svl),
}
"""File suffix -> (parser, writer) of the label formats."""


def format_of(path_name: str) -> str:
    suffix = "." + path_name.rsplit(".", 1)[-1].lower() if "." in path_name else ""
    if suffix not in FORMATS:
        raise DatasetError(
            f"{path_name}: unknown label format {suffix or '(no suffix)'}; use .txt (Audacity), .csv or .svl (Sonic "
            "Visualiser)"
        )
    return suffix
