"""One typed record per table row: the single source of truth of the dataset's tables.

Each dataclass below is one table. Field annotations give the column's type
(``X | None`` means the column may be null; ``datetime`` is a UTC timestamp with
microseconds, ``list[str]`` a list of strings); ``col(...)`` gives its description,
units and constraints. :mod:`choreo.dataset.schema` derives both the JSON Schemas in
``schemas/`` and the Arrow schemas of the Parquet files from these classes, so
columns are written down once. Time bases and beat conventions are defined in
:mod:`choreo.dataset.timebase`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

DANCE_TYPES: dict[str, str] = {"C": "Cha-cha", "R": "Rumba", "T": "Tango", "W": "Waltz"}
"""Dance type codes of the ChoreoNet release and their names."""

DANCE_TYPE_PATTERN = r"^[A-Za-z][A-Za-z0-9]{0,15}$"
"""Form of a dance type code; which codes a dataset may use is the release's plus those its manifest declares."""


@dataclass(frozen=True, kw_only=True)
class DanceType:
    """A dance type a dataset declares in its manifest beyond the release's (e.g. an AIST++ genre).

    ``beats_per_bar`` sets the downbeat tracker's bar length; ``min_bpm`` to ``max_bpm`` is
    the tempo range the beat tracker searches and the validator compares dances against.
    """

    code: str  # e.g. 'gBR'; letters and digits, starts with a letter
    name: str  # e.g. 'Break'
    beats_per_bar: int  # [beats]
    min_bpm: float  # [bpm]
    max_bpm: float  # [bpm]

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def known_dance_types(declared: Iterable[DanceType] = ()) -> dict[str, str]:
    """Code -> name of every dance type a dataset may use: the release's, then ``declared`` (its manifest's)."""
    return {**DANCE_TYPES, **{d.code: d.name for d in declared}}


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


_DANCE_TYPE_DOC = "Dance type code: C, R, T, W (the release's) or one the manifest declares in dance_types."


def _f(description: str, **kw: Any) -> Any:
    return field(metadata=col(description, **kw))


@dataclass(frozen=True, kw_only=True)
class Track:
    """A music file of the dataset."""

    track_id: str = _f("Track key, e.g. 'W-12' for the release's music/W/12.mp3.", pattern=ID_PATTERN)
    dance_type: str = _f(_DANCE_TYPE_DOC, pattern=DANCE_TYPE_PATTERN)
    title: str = _f("Human-readable title.", min_length=1)
    path: str = _f("Audio file, relative to the dataset directory (POSIX).", pattern=REL_PATH_PATTERN)
    sha256: str | None = _f(
        "SHA-256 of the audio file; null when the file was absent at import.", pattern=SHA256_PATTERN
    )
    duration_s: float | None = _f("Length of the decoded audio [s].", exclusive_minimum=0)
    header_duration_s: float | None = _f("Length the file's header claims [s].", exclusive_minimum=0)
    sample_rate_hz: int | None = _f("Sample rate [Hz].", minimum=1)
    n_channels: int | None = _f("Audio channels.", minimum=1)
    release_dance_id: int | None = _f("dance_id of the music in the ChoreoNet release, if imported from it.", minimum=0)


@dataclass(frozen=True, kw_only=True)
class Beat:
    """One beat of a track's beat grid; detected and corrected grids are kept apart."""

    track_id: str = _f("Track key.", pattern=ID_PATTERN)
    grid: str = _f("Which grid: 'detected' (beat tracker) or 'corrected' (edited by a person).", enum=BEAT_GRIDS)
    beat_index: int = _f("Grid beat index, from 0 (see choreo.dataset.timebase).", minimum=0)
    time_s: float = _f("Time of the beat [s].", minimum=0)
    bar_index: int | None = _f("Bar of the beat, from 0; null when bars are unknown.", minimum=0)
    beat_in_bar: int | None = _f("Position in its bar, 1 = downbeat; null when unknown.", minimum=1)


@dataclass(frozen=True, kw_only=True)
class Cau:
    """A choreographic action unit, a special token, or a declared no-motion token."""

    cau: str = _f("CAU name '<type>-<figure>-<variant>', or a token (SOD, EOD, NIL, HOLD, START).", pattern=CAU_PATTERN)
    dance_type: str | None = _f(
        "Dance type the CAU belongs to (the release's or one the manifest declares); null for tokens usable in any "
        "dance.",
        pattern=DANCE_TYPE_PATTERN,
    )
    kind: str = _f(
        "'motion' (has or should have a clip), 'special' (SOD/EOD/NIL) or 'no_motion' (declared, e.g. HOLD).",
        enum=CAU_KINDS,
    )
    n_beats: int | None = _f("Beats the CAU lasts; null when it varies (HOLD, START, SOD, EOD).", minimum=1)
    figure: int | None = _f("Figure number from the name; 0 = entry/ending figure.", minimum=0)
    variant: int | None = _f("Variant number from the name.", minimum=0)


@dataclass(frozen=True, kw_only=True)
class C3dFile:
    """A motion-capture file, stored content-addressed under c3d/<sha256>.c3d."""

    c3d_id: str = _f("C3D key: the file's name without extension in the release (e.g. '14').", pattern=ID_PATTERN)
    sha256: str | None = _f("SHA-256 of the file; null when the file was absent at import.", pattern=SHA256_PATTERN)
    path: str | None = _f("Stored file relative to the dataset; null when absent.", pattern=REL_PATH_PATTERN)
    frame_rate_hz: float | None = _f("Point frame rate [Hz].", exclusive_minimum=0)
    n_frames: int | None = _f("Frames stored in the file.", minimum=0)
    first_frame: int | None = _f(
        "Header's first frame number (mocap frames count from the first stored frame, not from this).", minimum=0
    )
    n_markers: int | None = _f("Point markers in the file.", minimum=0)
    units: str | None = _f("Point units ('mm' or 'm').")


@dataclass(frozen=True, kw_only=True)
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
    release_half_start_frame: float | None = _f(
        "The release's fake_start_frame (same span at half rate), kept verbatim."
    )
    release_half_end_frame: float | None = _f("The release's fake_end_frame, kept verbatim.")


@dataclass(frozen=True, kw_only=True)
class Choreography:
    """One revision of an annotated dance of one track by one annotator (append-only)."""

    choreography_id: str = _f("Choreography key, stable across revisions.", pattern=ID_PATTERN)
    revision: int = _f("Revision number, from 1; a new edit appends revision + 1.", minimum=1)
    name: str = _f("Dance name, e.g. 'DANCE_W_12'.", min_length=1)
    track_id: str = _f("Track key.", pattern=ID_PATTERN)
    dance_type: str = _f(_DANCE_TYPE_DOC, pattern=DANCE_TYPE_PATTERN)
    annotator: str = _f("Who wrote this revision.", min_length=1)
    status: str = _f("Review status of this revision.", enum=CHOREOGRAPHY_STATUSES)
    start_s: float = _f("Time of dance beat 0, where the first step starts [s].", minimum=0)
    end_s: float | None = _f("Time where the last step ends [s]; null until known.", minimum=0)
    grid_offset_beat: int | None = _f("Grid beat of dance beat 0; null until aligned to a grid.", minimum=0)
    created_at: datetime = _f(
        "When the revision was written (UTC, microseconds; ISO 8601 '2026-01-31T12:00:00Z' in JSON)."
    )
    comment: str | None = _f("What changed, or a reviewer's comment.")
    release_order: int | None = _f("Position in the release's choreography/<type>.json, from 0.", minimum=0)
    session_id: str | None = field(  # added after format 1: see ADDED_COLUMNS
        default=None,
        metadata=col(
            "Where the revision was written: the sign-in session of its account (e.g. 'app-3f9c0a1b2c4d'), or the "
            "origin of a revision no person typed ('import:label-studio', 'model:<run>'); null in a dataset without "
            "accounts and in revisions written before sessions were recorded."
        ),
    )


@dataclass(frozen=True, kw_only=True)
class Step:
    """One step (CAU occurrence) of a choreography revision."""

    choreography_id: str = _f("Choreography key.", pattern=ID_PATTERN)
    revision: int = _f("Choreography revision the step belongs to.", minimum=1)
    position: int = _f("Order of the step in the dance, from 0.", minimum=0)
    cau: str = _f("CAU name or token.", pattern=CAU_PATTERN)
    start_beat: int = _f("First dance beat of the step (see choreo.dataset.timebase).", minimum=0)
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

ADDED_COLUMNS: dict[str, tuple[str, ...]] = {"choreographies": ("session_id",)}
"""Nullable columns a table gained after its first format: table files and frames written before lack them, and
are read with the column null (the next commit writes it)."""

PRIMARY_KEYS: dict[str, tuple[str, ...]] = {
    "tracks": ("track_id",),
    "beats": ("track_id", "grid", "beat_index"),
    "caus": ("cau",),
    "c3d_files": ("c3d_id",),
    "clips": ("clip_id",),
    "choreographies": ("choreography_id", "revision"),
    "steps": ("choreography_id", "revision", "position"),
}


# -- music features: what 'choreo features' computes, cached per audio file and settings --

FEATURE_KINDS = ("activations", "chroma", "tracking")


@dataclass(frozen=True, kw_only=True)
class FeatureFile:
    """A cached feature file of one audio file, keyed by the audio's SHA-256, its kind and its settings."""

    audio_sha256: str = _f("SHA-256 of the audio the features were computed from.", pattern=SHA256_PATTERN)
    kind: str = _f(
        "'activations' (beat, onset, downbeat RNNs at 100 fps), 'chroma' (deep chroma at 10 fps) or 'tracking' (DBN "
        "beats and bar positions).",
        enum=FEATURE_KINDS,
    )
    settings_key: str = _f("Hash of the settings and versions that produced the file.", pattern=r"^[0-9a-f]{16}$")
    settings_json: str = _f("Those settings, as JSON.", min_length=2)
    path: str = _f("Parquet file relative to the dataset.", pattern=REL_PATH_PATTERN)
    fps: float | None = _f("Frame rate of frame-wise features [fps]; null for tracking results.", exclusive_minimum=0)
    n_rows: int = _f("Rows in the file (frames, or beats for tracking).", minimum=0)
    duration_s: float = _f("Length of the decoded audio the features cover [s].", minimum=0)
    compute_s: float = _f("Wall time spent computing the file [s].", minimum=0)
    created_at: datetime = _f("When it was computed (UTC).")


TABLES.update({"features": FeatureFile})
PRIMARY_KEYS.update({"features": ("audio_sha256", "kind", "settings_key")})


def columns(table: str) -> list[str]:
    """Column names of a table, in order."""
    return [f.name for f in dataclasses.fields(TABLES[table])]


# -- motion capture --
# Derived motion-capture tables. Per-frame data (joint centres, rotations) lives in
# content-addressed blobs under skeleton/ referenced from `skeletons` rows; the
# tables hold what is queried: per-marker gaps, bone lengths, beats, summaries.
SETTINGS_HASH_PATTERN = r"^[0-9a-f]{16}$"


@dataclass(frozen=True, kw_only=True)
class C3dMarker:
    """One marker (point) of a C3D file, with its gaps as stored in the file (before any filling)."""

    c3d_id: str = _f("C3D file key.", pattern=ID_PATTERN)
    marker_index: int = _f("Position of the point in the file's POINT:LABELS, from 0.", minimum=0)
    label: str = _f("Marker label without the subject prefix, e.g. 'LFHD'.", min_length=1)
    raw_label: str = _f("Label as stored, e.g. 'vskvsk2:LFHD'.", min_length=1)
    subject: str | None = _f("Subject prefix of the label (text before ':'); null when unprefixed.")
    n_missing_frames: int = _f(
        "Frames where the marker is missing (NaN, negative residual or exactly (0, 0, 0)) [frames].", minimum=0
    )
    missing_share: float = _f("n_missing_frames / the file's n_frames.", minimum=0)
    n_gaps: int = _f("Runs of consecutive missing frames.", minimum=0)
    longest_gap_frames: int = _f("Length of the longest run of missing frames [frames].", minimum=0)
    longest_gap_start_frame: int | None = _f(
        "First mocap frame of the longest gap; null without gaps [frames].", minimum=0
    )


@dataclass(frozen=True, kw_only=True)
class Skeleton:
    """A skeleton solved from one C3D file's markers with given solver settings; frames in a blob."""

    c3d_id: str = _f("C3D file key.", pattern=ID_PATTERN)
    settings_hash: str = _f(
        "First 16 hex digits of the SHA-256 of the solver version, settings and marker mapping.",
        pattern=SETTINGS_HASH_PATTERN,
    )
    c3d_sha256: str = _f(
        "SHA-256 of the C3D file solved; a different file under the same key means the row is stale.",
        pattern=SHA256_PATTERN,
    )
    solver: str = _f("Solver name and version, e.g. 'plug-in-gait/1'.", min_length=1)
    path: str = _f(
        "NPZ blob with the per-frame data (skeleton/<sha256>.npz), relative to the dataset.", pattern=REL_PATH_PATTERN
    )
    subject: str | None = _f("Subject prefix of the markers; null when unprefixed.")
    frame_rate_hz: float = _f("Frame rate of the solved frames [Hz].", exclusive_minimum=0)
    n_frames: int = _f("Frames solved (all stored frames of the file) [frames].", minimum=1)
    n_joints: int = _f("Joints of the skeleton, end sites included.", minimum=1)
    solved_share: float = _f("Share of (frame, joint) rotations solved.", minimum=0)
    fk_mean_error_mm: float | None = _f(
        "Mean distance between forward-kinematics and solved joint centres [mm]; null when none solved.", minimum=0
    )
    fk_p95_error_mm: float | None = _f("95th percentile of that distance [mm].", minimum=0)
    unsolved: list[str] | None = _f(
        "What could not be solved and why, one entry per joint or segment; null when everything was."
    )
    created_at: datetime = _f("When the skeleton was solved (UTC).")


@dataclass(frozen=True, kw_only=True)
class SkeletonBone:
    """One joint of a solved skeleton: its parent and rest offset, i.e. the subject's bone."""

    c3d_id: str = _f("C3D file key.", pattern=ID_PATTERN)
    settings_hash: str = _f("Solver settings hash of the skeleton.", pattern=SETTINGS_HASH_PATTERN)
    joint: str = _f("Joint name, e.g. 'LKnee'.", min_length=1)
    parent: str | None = _f("Parent joint; null for the root ('Hips').")
    offset_x_mm: float = _f("Rest offset from the parent joint, parent segment frame x (forward) [mm].")
    offset_y_mm: float = _f("Rest offset, parent frame y (left) [mm].")
    offset_z_mm: float = _f("Rest offset, parent frame z (up) [mm].")
    length_mm: float = _f("Bone length: norm of the offset [mm].", minimum=0)
    solved_share: float = _f("Share of frames where the joint's position and rotation were solved.", minimum=0)


@dataclass(frozen=True, kw_only=True)
class KinematicBeat:
    """A moment of sudden limb deceleration in a clip (a local minimum of end-effector speed)."""

    clip_id: str = _f("Clip key.", pattern=ID_PATTERN)
    beat_index: int = _f("Order of the kinematic beat in the clip, from 0.", minimum=0)
    frame: float = _f(
        "Mocap frame of the beat in the clip's C3D file (see choreo.dataset.timebase) [frames].", minimum=0
    )
    time_s: float = _f("Time of the beat from the clip's start_frame [s].", minimum=0)
    speed_mm_s: float = _f("Smoothed summed end-effector speed at the beat [mm/s].", minimum=0)
    drop_mm_s: float = _f("How far the speed fell into this minimum (prominence) [mm/s].", minimum=0)


@dataclass(frozen=True, kw_only=True)
class ClipKinematics:
    """Kinematic-beat summary of a clip, against the beats the clip is said to last."""

    clip_id: str = _f("Clip key.", pattern=ID_PATTERN)
    c3d_sha256: str = _f("SHA-256 of the C3D file the beats were detected in.", pattern=SHA256_PATTERN)
    method: str = _f("Detector and its settings, e.g. 'speed-minima/1 effectors=... sigma_s=0.05 ...'.", min_length=1)
    n_kinematic_beats: int = _f("Kinematic beats detected in the clip.", minimum=0)
    n_beats: int | None = _f("The clip's beats (musical); null when the clip has none.", minimum=1)
    kinematic_per_musical_beat: float | None = _f("n_kinematic_beats / n_beats; null without n_beats.", minimum=0)
    beat_hit_share: float | None = _f(
        "Share of the clip's evenly spaced musical beats with a kinematic beat within tolerance_s.", minimum=0
    )
    tolerance_s: float = _f("Tolerance of beat_hit_share [s].", exclusive_minimum=0)


TABLES.update(
    {
        "c3d_markers": C3dMarker,
        "skeletons": Skeleton,
        "skeleton_bones": SkeletonBone,
        "kinematic_beats": KinematicBeat,
        "clip_kinematics": ClipKinematics,
    }
)
PRIMARY_KEYS.update(
    {
        "c3d_markers": ("c3d_id", "marker_index"),
        "skeletons": ("c3d_id", "settings_hash"),
        "skeleton_bones": ("c3d_id", "settings_hash", "joint"),
        "kinematic_beats": ("clip_id", "beat_index"),
        "clip_kinematics": ("clip_id",),
    }
)
