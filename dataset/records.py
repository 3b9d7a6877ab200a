"""One typed record per table row: the single source of truth of the dataset's tables.

Each dataclass below is one table. Field annotations give the column's type
(``X | None`` means the column may be null); ``col(...)`` gives its description,
units and constraints. :mod:`dataset.schema` derives both the JSON Schemas in
``schemas/`` and the Arrow schemas of the Parquet files from these classes, so
columns are written down once. Time bases and beat conventions are defined in
:mod:`dataset.timebase`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

DANCE_TYPES: dict[str, str] = {"C": "Cha-cha", "R": "Rumba", "T": "Tango", "W": "Waltz"}
"""Dance type codes of the ChoreoNet release and their names."""

SPECIAL_TOKENS: dict[str, str] = {
    "SOD": "start of dance (sequence start token)",
    "EOD": "end of dance (sequence end token)",
    "NIL": "wait one beat",
}
"""The paper's special tokens. They have no motion; NIL lasts exactly one beat."""

NO_MOTION_TOKENS: dict[str, str] = {
    "HOLD": "hold the current pose for the step's beats",
    "START": "stand before the first figure for the step's beats",
}
"""Tokens the release uses in sequences that are declared to have no motion clip."""

CHOREOGRAPHY_STATUSES = ("draft", "submitted", "approved")
BEAT_GRIDS = ("detected", "corrected")
CAU_KINDS = ("motion", "special", "no_motion")

ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.:@#+-]*$"
SHA256_PATTERN = r"^[0-9a-f]{64}$"
# A dataset-relative POSIX path: no leading '/', no drive letter, no backslash, no '..'.
REL_PATH_PATTERN = r"^(?![A-Za-z]:)(?!/)(?!.*\\)(?!(.*/)?\.\.(/|$)).+$"
CAU_PATTERN = r"^(?:[CRTW]-\d+-\d+|SOD|EOD|NIL|HOLD|START|[A-Za-z][A-Za-z0-9_-]*)$"
TIMESTAMP_PATTERN = r"^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}(\.\d+)?Z$"


def col(
    description: str,
    *,
    enum: tuple[str, ...] | None = None,
    minimum: float | None = None,
    exclusive_minimum: float | None = None,
    pattern: str | None = None,
    min_length: int | None = None,
) -> dict[str, Any]:
    """Column metadata for a record field (description with units, constraints)."""
    meta: dict[str, Any] = {"description": description}
    if enum is not None:
        meta["enum"] = list(enum)
    if minimum is not None:
        meta["minimum"] = minimum
    if exclusive_minimum is not None:
        meta["exclusiveMinimum"] = exclusive_minimum
    if pattern is not None:
        meta["pattern"] = pattern
    if min_length is not None:
        meta["minLength"] = min_length
    return meta


def _f(description: str, **kw: Any) -> Any:
    return field(metadata=col(description, **kw))


@dataclass(frozen=True)
class Track:
    """A music file of the dataset."""

    track_id: str = _f("Track key, e.g. 'W-12' for the release's music/W/12.mp3.", pattern=ID_PATTERN)
    dance_type: str = _f("Dance type code.", enum=tuple(DANCE_TYPES))
    title: str = _f("Human-readable title.", min_length=1)
    path: str = _f("Audio file, relative to the dataset directory (POSIX).", pattern=REL_PATH_PATTERN)
    sha256: str | None = _f("SHA-256 of the audio file; null when the file was absent at import.", pattern=SHA256_PATTERN)
    duration_s: float | None = _f("Length of the decoded audio [s].", exclusive_minimum=0)
    header_duration_s: float | None = _f("Length the file's header claims [s].", exclusive_minimum=0)
    sample_rate_hz: int | None = _f("Sample rate [Hz].", minimum=1)
    n_channels: int | None = _f("Audio channels.", minimum=1)
    release_dance_id: int | None = _f("dance_id of the music in the ChoreoNet release, if imported from it.", minimum=0)


@dataclass(frozen=True)
class Beat:
    """One beat of a track's beat grid; detected and corrected grids are kept apart."""

    track_id: str = _f("Track key.", pattern=ID_PATTERN)
    grid: str = _f("Which grid: 'detected' (beat tracker) or 'corrected' (edited by a person).", enum=BEAT_GRIDS)
    beat_index: int = _f("Grid beat index, from 0 (see dataset.timebase).", minimum=0)
    time_s: float = _f("Time of the beat [s].", minimum=0)
    bar_index: int | None = _f("Bar of the beat, from 0; null when bars are unknown.", minimum=0)
    beat_in_bar: int | None = _f("Position in its bar, 1 = downbeat; null when unknown.", minimum=1)


@dataclass(frozen=True)
class Cau:
    """A choreographic action unit, a special token, or a declared no-motion token."""

    cau: str = _f("CAU name '<type>-<figure>-<variant>', or a token (SOD, EOD, NIL, HOLD, START).", pattern=CAU_PATTERN)
    dance_type: str | None = _f("Dance type the CAU belongs to; null for tokens usable in any dance.", enum=tuple(DANCE_TYPES))
    kind: str = _f("'motion' (has or should have a clip), 'special' (SOD/EOD/NIL) or 'no_motion' (declared, e.g. HOLD).", enum=CAU_KINDS)
    n_beats: int | None = _f("Beats the CAU lasts; null when it varies (HOLD, START, SOD, EOD).", minimum=1)
    figure: int | None = _f("Figure number from the name; 0 = entry/ending figure.", minimum=0)
    variant: int | None = _f("Variant number from the name.", minimum=0)


@dataclass(frozen=True)
class C3dFile:
    """A motion-capture file, stored content-addressed under c3d/<sha256>.c3d."""

    c3d_id: str = _f("C3D key: the file's name without extension in the release (e.g. '14').", pattern=ID_PATTERN)
    sha256: str | None = _f("SHA-256 of the file; null when the file was absent at import.", pattern=SHA256_PATTERN)
    path: str | None = _f("Stored file relative to the dataset; null when absent.", pattern=REL_PATH_PATTERN)
    frame_rate_hz: float | None = _f("Point frame rate [Hz].", exclusive_minimum=0)
    n_frames: int | None = _f("Frames stored in the file.", minimum=0)
    first_frame: int | None = _f("Header's first frame number (mocap frames count from the first stored frame, not from this).", minimum=0)
    n_markers: int | None = _f("Point markers in the file.", minimum=0)
    units: str | None = _f("Point units ('mm' or 'm').")


@dataclass(frozen=True)
class Clip:
    """A CAU's motion: a frame range of a C3D file."""

    clip_id: str = _f("Clip key.", pattern=ID_PATTERN)
    cau: str = _f("CAU the clip shows.", pattern=CAU_PATTERN)
    c3d_id: str = _f("C3D file key.", pattern=ID_PATTERN)
    start_frame: float = _f("First mocap frame of the clip (fractional allowed) [frames].", minimum=0)
    end_frame: float = _f("End mocap frame, exclusive [frames].", minimum=0)
    frame_rate_hz: float = _f("Frame rate of the frame numbers [Hz].", exclusive_minimum=0)
    n_beats: int | None = _f("Beats the clip lasts; null when the source left it empty.", minimum=1)
    release_row: int | None = _f("1-based data row in the release's movement_interval.csv.", minimum=1)
    release_half_start_frame: float | None = _f("The release's fake_start_frame (same span at half rate), kept verbatim.")
    release_half_end_frame: float | None = _f("The release's fake_end_frame, kept verbatim.")


@dataclass(frozen=True)
class Choreography:
    """One revision of an annotated dance of one track by one annotator (append-only)."""

    choreography_id: str = _f("Choreography key, stable across revisions.", pattern=ID_PATTERN)
    revision: int = _f("Revision number, from 1; a new edit appends revision + 1.", minimum=1)
    name: str = _f("Dance name, e.g. 'DANCE_W_12'.", min_length=1)
    track_id: str = _f("Track key.", pattern=ID_PATTERN)
    dance_type: str = _f("Dance type code.", enum=tuple(DANCE_TYPES))
    annotator: str = _f("Who wrote this revision.", min_length=1)
    status: str = _f("Review status of this revision.", enum=CHOREOGRAPHY_STATUSES)
    start_s: float = _f("Time of dance beat 0, where the first step starts [s].", minimum=0)
    end_s: float | None = _f("Time where the last step ends [s]; null until known.", minimum=0)
    grid_offset_beat: int | None = _f("Grid beat of dance beat 0; null until aligned to a grid.", minimum=0)
    created_at: str = _f("When the revision was written, UTC ISO 8601 ('2026-01-31T12:00:00Z').", pattern=TIMESTAMP_PATTERN)
    comment: str | None = _f("What changed, or a reviewer's comment.")
    release_order: int | None = _f("Position in the release's choreography/<type>.json, from 0.", minimum=0)


@dataclass(frozen=True)
class Step:
    """One step (CAU occurrence) of a choreography revision."""

    choreography_id: str = _f("Choreography key.", pattern=ID_PATTERN)
    revision: int = _f("Choreography revision the step belongs to.", minimum=1)
    position: int = _f("Order of the step in the dance, from 0.", minimum=0)
    cau: str = _f("CAU name or token.", pattern=CAU_PATTERN)
    start_beat: int = _f("First dance beat of the step (see dataset.timebase).", minimum=0)
    n_beats: int = _f("Beats the step lasts.", minimum=1)


TABLES: dict[str, type] = {
    "tracks": Track,
    "beats": Beat,
    "caus": Cau,
    "c3d_files": C3dFile,
    "clips": Clip,
    "choreographies": Choreography,
    "steps": Step,
}
"""Table name -> record class, in dependency order."""

PRIMARY_KEYS: dict[str, tuple[str, ...]] = {
    "tracks": ("track_id",),
    "beats": ("track_id", "grid", "beat_index"),
    "caus": ("cau",),
    "c3d_files": ("c3d_id",),
    "clips": ("clip_id",),
    "choreographies": ("choreography_id", "revision"),
    "steps": ("choreography_id", "revision", "position"),
}


def columns(table: str) -> list[str]:
    """Column names of a table, in order."""
    return [f.name for f in dataclasses.fields(TABLES[table])]
