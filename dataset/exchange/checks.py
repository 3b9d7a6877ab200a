"""What an exchange file brings in, checked before anything is stored: the one check for every format.

Files made in other tools, or by strangers, are untrusted input. Each reader parses with bounded
sizes (:data:`MAX_EXCHANGE_BYTES` per file, :data:`MAX_RECORDS` records, :data:`MAX_FIELD_CHARS` per
field), reads numbers of seconds strictly (:func:`seconds`: no ``1_0``, no ``nan``), parses JSON
strictly (:func:`strict_json`: no NaN or Infinity, no nesting past the decoder's limit) and checks its
fields' types against a JSON Schema (:func:`check_schema`). What the reader returns then goes through
:func:`check_segments` with the limits of the dataset it goes into (:class:`Limits`): every time
finite, non-negative and inside the track (its duration is the bound, so no allocation depends on a
number in the file), every label in the dance type's vocabulary. Messages name the file, the record
and the problem, with numbers and strings shortened (:func:`short`).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

from choreo import schemas
from choreo.dataset.exchange.segments import Segment
from choreo.dataset.store import DatasetError

MAX_EXCHANGE_BYTES = 16 << 20  # one exchange file; a label file of a long song is a few hundred kB
MAX_RECORDS = 200_000  # lines, points, regions or observations in one file
MAX_FIELD_CHARS = 128 << 10  # one CSV field
MAX_LABEL_CHARS = 200  # one label (a CAU name is a few characters)
MAX_NAME_CHARS = 80  # an annotator's name, as check_annotator allows
TIME_SLACK_S = 1.0  # how far past the track's duration a time may lie (a dance's last step may end after the music)
UNKNOWN_DURATION_S = 6 * 3600.0  # the bound where a track's duration is not known: six hours
SEQUENCE_TOKENS = ("SOD", "EOD")  # the model's sequence markers: never a step of a dance

_SECONDS = re.compile(r"[+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]{1,3})?")
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")


def short(x: Any, width: int = 40) -> str:
    """``x`` as a message shows it: a number of at most a dozen digits, a string cut to ``width`` characters."""
    if isinstance(x, bool) or x is None:
        return repr(x)
    if isinstance(x, int):
        digits = len(str(abs(x))) if abs(x) < 10**60 else None
        return repr(x) if digits is not None and digits <= 15 else "a number of more than 15 digits"
    if isinstance(x, float):
        return f"{x:.6g}"
    text = x if isinstance(x, str) else type(x).__name__
    if len(text) > width:
        return repr(text[:width]) + f"... ({len(text)} characters)"
    return repr(text)


def seconds(text: str, where: str, what: str) -> float:
    """A number of seconds written as a plain decimal (``12``, ``0.5``, ``1e-3``): finite and non-negative.

    ``float`` alone would take ``1_0`` as ten, ``nan``, ``inf`` and a 5000-digit number."""
    t = text.strip()
    if len(t) > 40 or not _SECONDS.fullmatch(t):
        raise DatasetError(f"{where}: {what} {short(t)} is not a number of seconds")
    x = float(t)
    if not math.isfinite(x):
        raise DatasetError(f"{where}: {what} {short(t)} is not a finite number of seconds")
    return x


def clean_name(name: Any, where: str) -> str:
    """A person's name from a file: control characters removed, runs of spaces made one, at most 80 characters."""
    text = " ".join(_CONTROL.sub(" ", str(name)).split())
    if not text:
        raise DatasetError(f"{where}: the name {short(str(name))} has no printable characters")
    if len(text) > MAX_NAME_CHARS:
        raise DatasetError(f"{where}: the name {short(text)} is longer than {MAX_NAME_CHARS} characters")
    return text


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number JSON allows")


def strict_json(text: str, source: str) -> Any:
    """JSON parsed as the standard says: NaN, Infinity and integers of over 4300 digits refused, deep nesting too."""
    try:
        return json.loads(text, parse_constant=_refuse_constant)
    except RecursionError:
        raise DatasetError(f"{source}: not valid JSON (nested too deeply)") from None
    except ValueError as exc:  # JSONDecodeError, NaN or Infinity, an integer past Python's digit limit
        why = "an integer of over 4300 digits" if "int_max_str_digits" in str(exc) else str(exc)[:200]
        raise DatasetError(f"{source}: not valid JSON ({why})") from None


def json_path(path: Iterable[Any]) -> str:
    """A record's place in a JSON document: ``[2].annotations[0].result``."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(the top level)"


_JSON_TYPES = {dict: "object", list: "array", str: "string", type(None): "null", bool: "boolean", int: "integer"}
_JSON_TYPES[float] = "number"


def schema_problem(e: Any) -> str:
    v, got = e.validator, e.instance
    if v == "type":
        want = e.validator_value if isinstance(e.validator_value, str) else " or ".join(e.validator_value)
        shown = "" if got is None else " " + short(got)
        return f"expected {want}, got {_JSON_TYPES.get(type(got), type(got).__name__)}{shown}"
    if v == "required":
        missing = [k for k in e.validator_value if isinstance(got, dict) and k not in got]
        return f"missing {', '.join(map(repr, missing))}"
    if v in ("maxItems", "minItems"):
        return f"{len(got)} items, {'at most' if v == 'maxItems' else 'at least'} {e.validator_value} allowed"
    if v == "maxLength":
        return f"{short(got)} is longer than {e.validator_value} characters"
    if v in ("minimum", "maximum"):
        return f"{short(got)} is {'below' if v == 'minimum' else 'above'} the {v} {short(e.validator_value)}"
    if v in ("anyOf", "oneOf"):
        return f"{short(got)} is none of the forms allowed here"
    return f"{short(got)} breaks '{v}'"


def check_schema(doc: Any, schema: str, source: str) -> None:
    """``doc`` against ``schemas/<schema>.schema.json``; the first problem (by place in the file) as a DatasetError."""
    errors = sorted(schemas.validator(schema).iter_errors(doc), key=lambda e: [str(p) for p in e.absolute_path])
    if errors:
        e = errors[0]
        raise DatasetError(
            f"{source}: {json_path(e.absolute_path)}: {schema_problem(e)} (schemas/{schema}.schema.json)"
        )


def count(n: int, source: str, what: str = "records") -> None:
    """Refuse a file past :data:`MAX_RECORDS` records, as soon as the reader gets there."""
    if n > MAX_RECORDS:
        raise DatasetError(f"{source}: more than {MAX_RECORDS} {what}; an exchange file holds one track's")


@dataclass(frozen=True, kw_only=True)
class Limits:
    """What a file's segments must fit: the track's duration [s] and, for steps, the dance type's vocabulary."""

    track_id: str
    duration_s: float | None  # None where the track's duration is unknown (its bound is then UNKNOWN_DURATION_S)
    dance_type: str | None = None
    vocabulary: frozenset[str] | None = None  # None for beats (their labels are bar positions)

    @property
    def bound_s(self) -> float:
        return (self.duration_s if self.duration_s is not None else UNKNOWN_DURATION_S) + TIME_SLACK_S

    def where(self) -> str:
        d = f"{self.duration_s:.3f} s long" if self.duration_s is not None else "of unknown duration"
        return f"track {self.track_id} ({d})"


@dataclass(frozen=True)
class Checked:
    segments: list[Segment]
    unknown: list[str]  # labels outside the vocabulary, kept (allow_unknown) in order of first use


def check_segments(
    segments: Sequence[Segment], limits: Limits, source: str, *, what: str = "segment", allow_unknown: bool = False
) -> Checked:
    """The segments if every one fits ``limits``, else DatasetError naming the first that does not.

    Times must be finite, non-negative, ordered (end >= start) and at most ``limits.bound_s``; labels at most
    :data:`MAX_LABEL_CHARS` characters without control characters, and (steps) in ``limits.vocabulary``. Unknown
    labels are refused all together, named, unless ``allow_unknown`` keeps them (listed in the result).
    """
    count(len(segments), source, what + "s")
    for i, s in enumerate(segments, 1):
        here = f"{source}: {what} {i}"
        for name, t in (("start", s.start_s), ("end", s.end_s)):
            if not isinstance(t, (int, float)) or isinstance(t, bool) or not math.isfinite(t) or t < 0:
                raise DatasetError(f"{here}: its {name} {short(t)} is not a finite, non-negative time in seconds")
            if t > limits.bound_s:
                raise DatasetError(
                    f"{here}: its {name} at {short(float(t))} s is after the audio ends ({limits.where()}); "
                    "is the file for this track, and are its times in seconds?"
                )
        if s.end_s < s.start_s:
            raise DatasetError(f"{here}: ends at {short(s.end_s)} s, before it starts at {short(s.start_s)} s")
        if len(s.label) > MAX_LABEL_CHARS or _CONTROL.search(s.label):
            raise DatasetError(
                f"{here}: the label {short(s.label)} is not a label (over {MAX_LABEL_CHARS} characters or with "
                "control characters)"
            )
    unknown: list[str] = []
    if limits.vocabulary is not None:
        seen = dict.fromkeys(s.label.strip() for s in segments if s.label.strip())
        unknown = [lab for lab in seen if lab not in limits.vocabulary]
        if unknown and not allow_unknown:
            shown = ", ".join(short(u, 20) for u in unknown[:10]) + (
                f" and {len(unknown) - 10} more" if len(unknown) > 10 else ""
            )
            raise DatasetError(
                f"{source}: {len(unknown)} label(s) not in the CAU library of dance type {limits.dance_type}: {shown}; "
                "fix them in the file, add the CAUs to the library, or pass --allow-unknown to keep them in a draft "
                "(validate then reports them as ref.cau)"
            )
    return Checked(list(segments), unknown)
