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
import re
import xml.etree.ElementTree as ET
from typing import Sequence
from xml.sax.saxutils import quoteattr

import defusedxml.ElementTree as SafeET
from defusedxml import DefusedXmlException

from choreo.dataset.exchange.checks import count, seconds, short
from choreo.dataset.exchange.segments import Segment
from choreo.dataset.store import DatasetError

SVL_RATE_HZ = 44100  # the frame rate of written .svl files; any rate is read


def _num(text: str, source: str, line: int, what: str) -> float:
    return seconds(text, f"{source}: line {line}", what)


def write_audacity(segments: Sequence[Segment]) -> str:
    return "".join(f"{s.start_s:.6f}\t{s.end_s:.6f}\t{s.label}\n" for s in segments)


def read_audacity(text: str, source: str) -> list[Segment]:
    out: list[Segment] = []
    for n, raw in enumerate(io.StringIO(text, newline=None), 1):  # line by line: a file of line breaks stays small
        line = raw.rstrip("\n")
        if not line.strip() or line.startswith("\\"):
            continue
        count(len(out) + 1, source, "labels")
        parts = line.split("\t")
        if len(parts) < 2:
            raise DatasetError(f"{source}: line {n}: expected 'start<TAB>end<TAB>label', got {line[:60]!r}")
        start, end = _num(parts[0], source, n, "start"), _num(parts[1], source, n, "end")
        if end < start:
            raise DatasetError(f"{source}: line {n}: ends at {short(end)} s before it starts at {short(start)} s")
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
    out: list[Segment] = []
    rows = csv.reader(io.StringIO(text, newline=""))  # csv's own limit: a field of at most 128 KiB
    while True:
        try:
            row = next(rows)
        except StopIteration:
            break
        except csv.Error as exc:  # a field over csv's 128 KiB limit, a NUL byte, a quote left open
            raise DatasetError(f"{source}: line {rows.line_num}: not a CSV row a label layer has ({exc})") from None
        n = rows.line_num
        if not row or not "".join(row).strip():
            continue
        if n == 1 and row[0].strip().lower() in ("time", "start", "frame"):
            continue  # a header line
        count(len(out) + 1, source, "rows")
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


_WHOLE = re.compile(r"[0-9]{1,15}")
_RATE = re.compile(r"[0-9]{1,9}(?:\.[0-9]{0,9})?")


def parse_xml(data: str | bytes, source: str, what: str) -> ET.Element:
    """The root of an XML document read with defusedxml: no entity declarations, no external references.

    Given bytes, the parser takes the encoding from the document (UTF-16 as well as UTF-8), so no check
    of the text can be bypassed by the encoding."""
    try:
        return SafeET.fromstring(data, forbid_dtd=False, forbid_entities=True, forbid_external=True)
    except DefusedXmlException:
        raise DatasetError(
            f"{source}: XML entity declarations and external references are not accepted in {what}"
        ) from None
    except (ET.ParseError, ValueError, LookupError) as exc:  # LookupError: an encoding Python does not know
        raise DatasetError(f"{source}: not a readable {what.split(' ', 1)[1]} ({str(exc)[:200]})") from None


def read_svl(text: str | bytes, source: str) -> list[Segment]:
    root = parse_xml(text, source, "a Sonic Visualiser layer")
    model = root.find("./data/model")
    ds_el = root.find("./data/dataset")
    if root.tag != "sv" or model is None or ds_el is None:
        raise DatasetError(f"{source}: no <model> and <dataset> under <sv><data>: not a Sonic Visualiser layer (.svl)")
    raw_rate = (model.get("sampleRate") or "").strip()
    rate = float(raw_rate) if _RATE.fullmatch(raw_rate) else 0.0
    if not rate > 0:
        raise DatasetError(f"{source}: the model's sampleRate {short(raw_rate)} is not a positive number")
    out: list[Segment] = []
    for n, p in enumerate(ds_el.iter("point"), 1):
        count(n, source, "points")
        frame, dur = (p.get("frame") or "").strip(), (p.get("duration") or "0").strip()
        if not (_WHOLE.fullmatch(frame) and _WHOLE.fullmatch(dur)):
            raise DatasetError(
                f"{source}: point {n}: frame {short(frame)} or duration {short(dur)} is not a whole, non-negative "
                "number of frames"
            )
        out.append(Segment(int(frame) / rate, (int(frame) + int(dur)) / rate, (p.get("label") or "").strip()))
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
