"""What exchange files bring back, written into a dataset through the store.

Beats read from any format become the track's ``corrected`` grid; steps become a draft
revision of the dance by the person named, on the grid the dance sits on; Label Studio's
completed annotations become one revision each, by their annotators, skipped when already
imported.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from choreo.dataset.annotation import check_annotator, save_draft
from choreo.dataset.choreography import StepSpec, history, latest, steps_of
from choreo.dataset.editing import specs_from_steps
from choreo.dataset.exchange.labelstudio import Completed
from choreo.dataset.exchange.segments import Segment, dance_segments, grid_from_instants, specs_from_segments
from choreo.dataset.music.grid import BeatGrid
from choreo.dataset.music.pipeline import DEFAULT_BEATS_PER_BAR, load_grid, save_corrected_grid
from choreo.dataset.music.placement import placement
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
        which_grid=which,
        grid=grid,
        offset_beat=placement(row, grid.times_s).offset_beat,
        specs=specs,
    )


def import_beats(ds: Dataset, track_id: str, beats: Sequence[Segment], source: str) -> tuple[BeatGrid, BeatGrid | None]:
    """Store beats as the track's corrected grid; returns (the new grid, the grid it replaces or None)."""
    tracks = ds.read("tracks")
    hit = tracks[tracks["track_id"] == track_id]
    if hit.empty:
        raise DatasetError(f"{ds.root}: no track '{track_id}'")
    try:
        _, before = load_grid(ds, track_id)
    except DatasetError:  # no grid yet: the imported one is the first
        before = None
    bpb = before.beats_per_bar if before is not None else DEFAULT_BEATS_PER_BAR.get(str(hit.iloc[0]["dance_type"]), 4)
    grid = grid_from_instants(beats, bpb, source)
    save_corrected_grid(ds, track_id, grid)
    return grid, before


def import_steps(
    ds: Dataset,
    dance: str,
    segments: Sequence[Segment],
    annotator: str,
    source: str,
    comment: str | None = None,
    base_revision: int | None = None,
    actor: object = None,
) -> tuple[int, list[StepSpec]]:
    """Append the segments as a draft revision of ``dance`` by ``annotator``; returns (revision, steps).

    ``base_revision`` is the revision the file was made from (a conflict if someone saved since);
    by default the current one. ``actor`` (:func:`choreo.dataset.accounts.authorize`): the annotator's signed-in
    session, or the importer's origin (``import:elan``), which the revision records.
    """
    annotator = check_annotator(annotator)
    d = dance_on_grid(ds, dance)
    specs = specs_from_segments(segments, d.grid.times_s, d.offset_beat, source)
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
    return rev, specs


LABEL_STUDIO_ORIGIN = "import:label-studio"  # its revisions are drafts by the Label Studio users, from this origin


@dataclass(frozen=True)
class LabelStudioImport:
    imported: list[tuple[str, int, str]]  # (choreography_id, revision, annotator)
    skipped: list[str]  # tags already imported


def import_label_studio(ds: Dataset, completed: Sequence[Completed], source: str) -> LabelStudioImport:
    """One draft revision per completed annotation, by its annotator, in the export's order.

    A task names the revision its pre-annotation showed; if someone other than an earlier
    Label Studio import saved the dance since, the import stops with a conflict before that
    annotation (the ones before it stay imported; running again skips them).
    """
    done, skipped = [], []
    for c in completed:
        cid = c.data.get("choreography_id")
        if not isinstance(cid, str):
            raise DatasetError(
                f"{source}: task {c.task_id} has no data.choreography_id; was it exported by 'choreo "
                "export-labelstudio'?"
            )
        h = history(ds, cid)
        if h.empty:
            raise DatasetError(f"{source}: task {c.task_id} names dance '{cid}', which the dataset does not have")
        if h["comment"].fillna("").str.contains(c.tag, regex=False).any():
            skipped.append(c.tag)
            continue
        shown = int(c.data.get("revision", 0))
        later = h[h["revision"] > shown]
        foreign = later[~later["comment"].fillna("").str.contains("label-studio task ", regex=False)]
        if not foreign.empty:
            r = foreign.iloc[0]
            raise ConflictError(
                f"{source}: task {c.task_id} shows revision {shown} of {cid}, but {r['annotator']} saved revision "
                f"{int(r['revision'])} at {r['created_at']} since; export the task again to annotate the current "
                "revision"
            )
        rev, _ = import_steps(
            ds,
            cid,
            c.segments,
            c.annotator,
            source,
            comment=f"{c.tag} ({source})",
            base_revision=int(h["revision"].max()),
            actor=LABEL_STUDIO_ORIGIN,
        )
        done.append((cid, rev, c.annotator))
    return LabelStudioImport(done, skipped)
