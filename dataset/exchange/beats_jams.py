"""Beat grids as JAMS files (the MIR convention, namespace ``beat``), with the ``jams`` library.

One annotation per grid: each beat an observation at its time with duration 0 and, where bars
are known, its position in the bar as the value (1 = downbeat). ``annotation_metadata.data_source``
says which grid it is ('detected' or 'corrected'); ``file_metadata.duration`` is the track's length.
"""

from __future__ import annotations

import io
import math

import jams

from choreo.dataset.exchange.checks import check_schema, json_path, strict_json
from choreo.dataset.exchange.segments import Segment
from choreo.dataset.music.grid import BeatGrid
from choreo.dataset.store import DatasetError


def write_jams(grids: dict[str, BeatGrid], duration_s: float, title: str, track_id: str) -> str:
    """JSON text of a JAMS file with one ``beat`` annotation per grid (``{'detected': ..., 'corrected': ...}``)."""
    j = jams.JAMS()
    j.file_metadata.duration = float(duration_s)
    j.file_metadata.title = title
    j.file_metadata.identifiers = jams.Sandbox(track_id=track_id)
    for which, grid in grids.items():
        a = jams.Annotation(namespace="beat", time=0.0, duration=float(duration_s))
        a.annotation_metadata = jams.AnnotationMetadata(data_source=which, annotation_tools="choreo-toolkit")
        for t, b in zip(grid.times_s, grid.beat_in_bar):
            a.append(time=float(t), duration=0.0, value=int(b) if grid.has_bars else None, confidence=None)
        j.annotations.append(a)
    buf = io.StringIO()
    j.save(buf, strict=True)
    return buf.getvalue()


def read_jams(text: str, source: str, which: str | None = None) -> list[Segment]:
    """The beats of one ``beat`` annotation as instants labelled with their bar position.

    ``which`` picks the annotation whose data_source it is; by default the file must hold one
    beat annotation, or one marked 'corrected'.
    """
    doc = strict_json(text, source)
    check_schema(doc, "jams_beats", source)
    try:
        j = jams.JAMS(**doc)
        j.validate(strict=True)
    except (jams.JamsError, jams.SchemaError, ValueError, KeyError, TypeError, AttributeError) as exc:
        where = json_path(getattr(exc, "absolute_path", ()) or ())
        why = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]  # jsonschema's first line
        raise DatasetError(f"{source}: not a readable JAMS file ({where}: {why})") from None
    beats = list(j.search(namespace="beat"))
    if which is not None:
        beats = [a for a in beats if a.annotation_metadata.data_source == which]
    elif len(beats) > 1:
        beats = [a for a in beats if a.annotation_metadata.data_source == "corrected"] or beats
    if len(beats) != 1:
        found = [a.annotation_metadata.data_source or "(unnamed)" for a in j.search(namespace="beat")]
        raise DatasetError(
            f"{source}: expected one beat annotation{f' from {which!r}' if which else ''}, found {len(beats)} (data "
            f"sources {found})"
        )
    return [Segment(float(o.time), float(o.time), _bar_position(o.value)) for o in beats[0].data]


def _bar_position(value: object) -> str:
    """A beat's position in the bar as a label ('1' = downbeat), or '' for none or a value that is no position."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        if value == int(value) and 0 < value < 1000:
            return str(int(value))
    return ""
