"""What exchange files bring back, written into a dataset through the store.

Beats read from any format become the track's ``corrected`` grid; steps become a draft
revision of the dance by the person named, on the grid the dance sits on; Label Studio's
completed annotations become one revision each, by their annotators, skipped when already
imported.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import pandas as pd

from choreo.dataset.annotation import check_annotator, new_dance, save_draft
from choreo.dataset.choreography import StepSpec, history, latest, steps_of
from choreo.dataset.editing import specs_from_steps
from choreo.dataset.exchange.checks import SEQUENCE_TOKENS, Limits, check_segments, short
from choreo.dataset.exchange.labelstudio import Completed
from choreo.dataset.exchange.segments import Segment, dance_segments, grid_from_instants, specs_from_segments
from choreo.dataset.music.grid import BeatGrid
from choreo.dataset.music.pipeline import DEFAULT_BEATS_PER_BAR, load_grid, save_corrected_grid
from choreo.dataset.music.placement import nearest_beat, placement
from choreo.dataset.store import ConflictError, Dataset, DatasetError


@dataclass(frozen=True, kw_only=True)
class DanceOnGrid:
    """A dance's current revision placed on its track's grid: what exports show and imports snap to."""

    choreography_id: str
    name: str
    track_id: str
    dance_type: str
    revision: int
    annotator: str
    status: str  # of the current revision: draft, submitted or approved
    which_grid: str
    grid: BeatGrid
    offset_beat: int
    specs: tuple[StepSpec, ...]

    def segments(self) -> list[Segment]:
        return dance_segments(self.specs, self.grid.times_s, self.offset_beat)


def dance_on_grid(ds: Dataset, dance: str) -> DanceOnGrid:
    """The current revision of a dance given by id or name, on its track's grid (corrected, else detected)."""
    t = ds.read_tables(["choreographies", "steps"])
    ch = latest(t["choreographies"])
    hit = ch[(ch["choreography_id"] == dance) | (ch["name"] == dance)]
    if hit.empty:
        raise DatasetError(f"{ds.root}: no dance '{dance}' (give its choreography_id or name)")
    if len(hit) > 1:
        raise DatasetError(
            f"{ds.root}: several dances are named '{dance}': {sorted(hit['choreography_id'])}; give the choreography_id"
        )
    row = hit.iloc[0]
    which, grid = load_grid(ds, str(row["track_id"]))
    if len(grid) < 2:
        raise DatasetError(
            f"{ds.root}: the {which} grid of {row['track_id']} has {len(grid)} beat(s); a dance needs a grid to sit on"
        )
    specs = tuple(specs_from_steps(steps_of(t["steps"], str(row["choreography_id"]), int(row["revision"]))))
    return DanceOnGrid(
        choreography_id=str(row["choreography_id"]),
        name=str(row["name"]),
        track_id=str(row["track_id"]),
        dance_type=str(row["dance_type"]),
        revision=int(row["revision"]),
        annotator=str(row["annotator"]),
        status=str(row["status"]),
        which_grid=which,
        grid=grid,
        offset_beat=placement(row, grid.times_s).offset_beat,
        specs=specs,
    )


def limits_of(ds: Dataset, track_id: str, dance_type: str | None = None) -> Limits:
    """What a file's segments must fit on ``track_id``: its duration and, given a dance type, the type's CAUs (its
    own and the special tokens, the sequence markers SOD and EOD left out)."""
    tables = ds.read_tables(["tracks", "caus"])
    tracks = tables["tracks"]
    hit = tracks[tracks["track_id"] == track_id]
    if hit.empty:
        raise DatasetError(f"{ds.root}: no track {short(track_id)}")
    d = hit.iloc[0]["duration_s"]
    duration = float(d) if d is not None and not pd.isna(d) and float(d) > 0 else None
    vocab = None
    if dance_type is not None:
        c = tables["caus"]
        own = c[(c["dance_type"] == dance_type).fillna(False) | c["dance_type"].isna()]["cau"].astype(str)
        vocab = frozenset(own) - set(SEQUENCE_TOKENS)
    return Limits(track_id=track_id, duration_s=duration, dance_type=dance_type, vocabulary=vocab)


def import_beats(ds: Dataset, track_id: str, beats: Sequence[Segment], source: str) -> tuple[BeatGrid, BeatGrid | None]:
    """Store beats as the track's corrected grid; returns (the new grid, the grid it replaces or None)."""
    limits = limits_of(ds, track_id)
    check_segments(beats, limits, source, what="beat")
    tracks = ds.read("tracks")
    hit = tracks[tracks["track_id"] == track_id]
    try:
        _, before = load_grid(ds, track_id)
    except DatasetError:  # no grid yet: the imported one is the first
        before = None
    bpb = before.beats_per_bar if before is not None else DEFAULT_BEATS_PER_BAR.get(str(hit.iloc[0]["dance_type"]), 4)
    grid = grid_from_instants(beats, bpb, source)
    save_corrected_grid(ds, track_id, grid)
    return grid, before


@dataclass(frozen=True, kw_only=True)
class StepsImport:
    """What an import of steps appended: the revision, its steps, and the labels kept outside the vocabulary."""

    revision: int
    specs: list[StepSpec]
    unknown: list[str]
    demoted: str | None = None  # what the import sent back to draft, as the app says it, or None

    def notes(self, dance: str) -> list[str]:
        return [f"{dance}: {self.demoted}"] if self.demoted else []


def import_steps(
    ds: Dataset,
    dance: str,
    segments: Sequence[Segment],
    annotator: str,
    source: str,
    comment: str | None = None,
    base_revision: int | None = None,
    actor: object = None,
    allow_unknown: bool = False,
) -> StepsImport:
    """Append the segments as a draft revision of ``dance`` by ``annotator``.

    ``base_revision`` is the revision the file was made from (a conflict if someone saved since);
    by default the current one. ``actor`` (:func:`choreo.dataset.accounts.authorize`): the annotator's signed-in
    session, or the importer's origin (``import:elan``), which the revision records. The segments pass
    :func:`~choreo.dataset.exchange.checks.check_segments` first; ``allow_unknown`` keeps labels outside the dance
    type's CAUs (the result lists them).
    """
    annotator = check_annotator(annotator)
    d = dance_on_grid(ds, dance)
    checked = check_segments(
        segments, limits_of(ds, d.track_id, d.dance_type), source, what="segment", allow_unknown=allow_unknown
    )
    specs = specs_from_segments(checked.segments, d.grid.times_s, d.offset_beat, source)
    rev = save_draft(
        ds,
        d.choreography_id,
        d.revision if base_revision is None else base_revision,
        specs,
        annotator,
        comment or f"imported from {source}",
        d.grid.times_s,
        d.offset_beat,
        actor=actor,
    )
    demoted = None
    if d.status in ("submitted", "approved"):  # the app asks before this; an import says it
        demoted = (
            f"revision {d.revision} was {d.status}; the import appends draft revision {rev}, so the dance is a draft "
            + ("again and its review starts again" if d.status == "approved" else "again")
            + f" (revision {d.revision} stays in the history)"
        )
    return StepsImport(revision=rev, specs=specs, unknown=checked.unknown, demoted=demoted)


@dataclass(frozen=True, kw_only=True)
class NewDanceImport:
    """A dance created from an exchange file: its id, its steps and the labels kept outside the vocabulary."""

    choreography_id: str
    name: str
    start_beat: int  # the grid beat it starts on
    which_grid: str
    specs: list[StepSpec]
    unknown: list[str]


def import_new_dance(
    ds: Dataset,
    track_id: str,
    dance_type: str,
    segments: Sequence[Segment],
    annotator: str,
    source: str,
    *,
    name: str | None = None,
    actor: object = None,
    allow_unknown: bool = False,
) -> NewDanceImport:
    """A new draft dance of ``track_id`` by ``annotator`` from a file's segments, through the same checks as an
    import into a dance that exists; it starts on the grid beat nearest the first labelled segment's start (the
    track's corrected grid, else its detected one). ``actor`` and ``name``: see
    :func:`choreo.dataset.annotation.new_dance`."""
    which, grid, start, specs, unknown = _plan_new_dance(ds, track_id, dance_type, segments, source, allow_unknown)
    row = new_dance(
        ds,
        track_id,
        check_annotator(annotator),
        grid.times_s,
        start,
        specs,
        comment=f"imported from {source}",
        actor=actor,
        name=name,
    )
    return NewDanceImport(
        choreography_id=row.choreography_id,
        name=row.name,
        start_beat=start,
        which_grid=which,
        specs=specs,
        unknown=unknown,
    )


def _plan_new_dance(
    ds: Dataset, track_id: str, dance_type: str, segments: Sequence[Segment], source: str, allow_unknown: bool
) -> tuple[str, BeatGrid, int, list[StepSpec], list[str]]:
    """(which grid, the grid, its start beat, the steps, the unknown labels) of a new dance; nothing written."""
    limits = limits_of(ds, track_id, dance_type)
    tracks = ds.read("tracks")
    track_type = str(tracks[tracks["track_id"] == track_id].iloc[0]["dance_type"])
    if track_type != dance_type:
        raise DatasetError(
            f"{ds.root}: track {track_id} is of dance type {track_type}, not {short(dance_type)}; give "
            f"--dance-type {track_type}, or a track of type {short(dance_type)}"
        )
    try:
        which, grid = load_grid(ds, track_id)
    except DatasetError as exc:
        raise DatasetError(
            f"{exc}; a new dance needs the track's beats: 'choreo features {ds.root} --tracks {track_id}' or "
            f"'choreo import-beats {ds.root} {track_id} FILE'"
        ) from None
    if len(grid) < 2:
        raise DatasetError(f"{ds.root}: the {which} grid of {track_id} has {len(grid)} beat(s); a dance needs more")
    checked = check_segments(segments, limits, source, what="segment", allow_unknown=allow_unknown)
    labelled = [s for s in checked.segments if s.label.strip()]
    if not labelled:
        raise DatasetError(f"{source}: no labelled segments; a dance needs at least one step")
    start = nearest_beat(grid.times_s, min(s.start_s for s in labelled))
    specs = specs_from_segments(checked.segments, grid.times_s, start, source)
    return which, grid, start, specs, checked.unknown


LABEL_STUDIO_ORIGIN = "import:label-studio"  # its revisions are drafts by the Label Studio users, from this origin


@dataclass(frozen=True)
class LabelStudioImport:
    imported: list[tuple[str, int, str]]  # (choreography_id, revision, annotator)
    skipped: list[str]  # tags already imported
    unknown: list[str] = field(default_factory=list)  # labels kept outside the vocabulary (allow_unknown)
    notes: list[str] = field(default_factory=list)  # dances the import sent back to draft


def _task_dance(ds: Dataset, c: Completed, source: str) -> str:
    """The dance a task names (its data.choreography_id), which the dataset must have."""
    cid = c.data.get("choreography_id")
    if not isinstance(cid, str):
        raise DatasetError(
            f"{source}: task {short(c.task_id)} has no data.choreography_id; was it exported by 'choreo "
            "export-labelstudio'? (a task made outside, audio only, becomes a new dance with --new --track TRACK "
            "--dance-type T)"
        )
    if history(ds, cid).empty:
        raise DatasetError(
            f"{source}: task {short(c.task_id)} names dance {short(cid)}, which the dataset does not have"
        )
    return cid


def import_label_studio(
    ds: Dataset,
    completed: Sequence[Completed],
    source: str,
    allow_unknown: bool = False,
    new_track: str | None = None,
    new_type: str | None = None,
) -> LabelStudioImport:
    """One draft revision per completed annotation, by its annotator, in the export's order.

    A task names the revision its pre-annotation showed; if someone other than an earlier
    Label Studio import saved the dance since, the import stops with a conflict before that
    annotation (the ones before it stay imported; running again skips them). Every annotation's
    steps are checked before the first is stored: a file with one unusable annotation stores none.
    A task made outside (no ``data.choreography_id``: audio only) needs ``new_track`` and ``new_type``:
    each of its completed annotations becomes a new draft dance of that track by its annotator.
    """
    outside = [c for c in completed if not isinstance(c.data.get("choreography_id"), str)]
    is_outside = {id(c) for c in outside}
    if outside and (new_track is None or new_type is None):
        _task_dance(ds, outside[0], source)  # the refusal that names the task
    for c in completed:  # the whole file checked first
        where = f"{source}: task {short(c.task_id)} annotation {short(c.annotation_id)}"
        if id(c) in is_outside:
            _plan_new_dance(ds, str(new_track), str(new_type), c.segments, where, allow_unknown)
            continue
        cid = _task_dance(ds, c, source)
        d = dance_on_grid(ds, cid)
        checked = check_segments(
            c.segments, limits_of(ds, d.track_id, d.dance_type), where, what="region", allow_unknown=allow_unknown
        )
        specs_from_segments(checked.segments, d.grid.times_s, d.offset_beat, source)
    done, skipped, unknown, notes = [], [], [], []
    for c in completed:
        if id(c) in is_outside:
            ch = ds.read("choreographies")
            mine = ch[(ch["track_id"] == new_track) & ch["comment"].fillna("").str.contains(c.tag, regex=False)]
            if not mine.empty:
                skipped.append(c.tag)
                continue
            which, grid, start, specs, new_unknown = _plan_new_dance(
                ds, str(new_track), str(new_type), c.segments, source, allow_unknown
            )
            row = new_dance(
                ds, str(new_track), c.annotator, grid.times_s, start, specs, comment=f"{c.tag} ({source})",
                actor=LABEL_STUDIO_ORIGIN,
            )  # fmt: skip
            done.append((row.choreography_id, 1, c.annotator))
            unknown += [u for u in new_unknown if u not in unknown]
            continue
        cid = _task_dance(ds, c, source)
        h = history(ds, cid)
        if h["comment"].fillna("").str.contains(c.tag, regex=False).any():
            skipped.append(c.tag)
            continue
        shown = int(c.data.get("revision", 0))  # an integer of at most 2**31 - 1 (the export's schema)
        current = int(h["revision"].max())
        if shown > current:
            raise DatasetError(
                f"{source}: task {short(c.task_id)} shows revision {shown} of {cid}, which has {current} revision(s); "
                "export the task again from this dataset"
            )
        later = h[h["revision"] > shown]
        foreign = later[~later["comment"].fillna("").str.contains("label-studio task ", regex=False)]
        if not foreign.empty:
            r = foreign.iloc[0]
            raise ConflictError(
                f"{source}: task {c.task_id} shows revision {shown} of {cid}, but {r['annotator']} saved revision "
                f"{int(r['revision'])} at {r['created_at']} since; export the task again to annotate the current "
                "revision"
            )
        got = import_steps(
            ds,
            cid,
            c.segments,
            c.annotator,
            source,
            comment=f"{c.tag} ({source})",
            base_revision=int(h["revision"].max()),
            actor=LABEL_STUDIO_ORIGIN,
            allow_unknown=allow_unknown,
        )
        done.append((cid, got.revision, c.annotator))
        unknown += [u for u in got.unknown if u not in unknown]
        notes += got.notes(cid)
    return LabelStudioImport(done, skipped, unknown, notes)
