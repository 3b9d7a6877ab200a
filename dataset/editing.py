"""Editing a step list: pure operations, undo/redo, replaying edits onto another revision, diffs, inline checks.

A dance is a tuple of :class:`~choreo.dataset.choreography.StepSpec` (CAU and beats);
start beats follow from the order (see :mod:`choreo.dataset.timebase`: contiguous from
dance beat 0, waits are ``NIL`` steps of one beat). Every operation is a frozen
record, so an edit can be shown ("place W-1-1 at beat 12"), undone, and replayed
onto someone else's revision when two annotators saved the same dance. Step
runs are half-open position ranges ``[start, end)``.

Nothing here reads or writes files; :mod:`choreo.dataset.annotation` saves the result.
Where the dance's beats fall in time is :mod:`choreo.dataset.music.placement`'s.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Sequence, Union

import numpy as np
import pandas as pd

from choreo.dataset.choreography import StepSpec
from choreo.dataset.timebase import step_at_beat, step_start_beats

Specs = tuple[StepSpec, ...]
NIL = "NIL"
HISTORY_DEPTH = 500  # undo steps kept per dance; older ones are dropped


class EditError(ValueError):
    """An edit that cannot apply to this step list (the message says why)."""


# -- operations ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Place:
    """Put ``cau`` at dance beat ``beat``: it fills a wait (NIL steps) there, else goes in before the step there.

    A beat inside a step snaps to that step's first beat; a beat past the end pads the
    dance with NIL waits up to it.
    """

    cau: str
    n_beats: int
    beat: int


@dataclass(frozen=True)
class Insert:
    """Insert ``cau`` before the step at ``index`` (``index == len`` appends)."""

    index: int
    cau: str
    n_beats: int


@dataclass(frozen=True)
class Replace:
    """Replace the run ``[start, end)`` by one step of ``cau``."""

    start: int
    end: int
    cau: str
    n_beats: int


@dataclass(frozen=True)
class Delete:
    start: int
    end: int


@dataclass(frozen=True)
class Move:
    """Move the run ``[start, end)`` so that it comes before the step now at ``to`` (``to == len``: to the end)."""

    start: int
    end: int
    to: int


@dataclass(frozen=True)
class Duplicate:
    """Repeat the run ``[start, end)`` right after itself."""

    start: int
    end: int


@dataclass(frozen=True)
class InsertNil:
    """Insert ``count`` one-beat waits before the step at ``index``."""

    index: int
    count: int = 1


Op = Union[Place, Insert, Replace, Delete, Move, Duplicate, InsertNil]


def _check_spec(cau: str, n_beats: int) -> StepSpec:
    if not cau:
        raise EditError("a step needs a CAU")
    if int(n_beats) < 1:
        raise EditError(f"{cau} would last {n_beats} beats; every step lasts at least 1 beat")
    if cau == NIL and int(n_beats) != 1:
        raise EditError(f"NIL is a wait of exactly one beat, not {n_beats}; insert several NIL steps to wait longer")
    return StepSpec(cau, int(n_beats))


def _check_run(specs: Specs, start: int, end: int) -> None:
    if not 0 <= start < end <= len(specs):
        raise EditError(
            f"steps [{start}, {end}) are not a run of this dance's {len(specs)} steps (positions count from 0)"
        )


def _check_index(specs: Specs, index: int) -> None:
    if not 0 <= index <= len(specs):
        raise EditError(f"position {index} is outside 0..{len(specs)}")


def apply(specs: Sequence[StepSpec], op: Op) -> Specs:
    """The step list after ``op``; raises :class:`EditError` when it does not apply."""
    s = tuple(specs)
    if isinstance(op, Place):
        new = _check_spec(op.cau, op.n_beats)
        if op.beat < 0:
            raise EditError(f"dance beats count from 0, got beat {op.beat}")
        starts = step_start_beats([x.n_beats for x in s])
        total = int(sum(x.n_beats for x in s))
        if op.beat >= total:
            return s + (StepSpec(NIL, 1),) * (op.beat - total) + (new,)
        k = step_at_beat(starts, [x.n_beats for x in s], op.beat)
        if k is None:  # cannot happen for 0 <= beat < total; kept as a clear error over a TypeError
            raise EditError(f"beat {op.beat} is inside no step of this dance")
        # Filling a wait: the CAU takes over exactly the NIL steps under its beats.
        j, covered = k, 0
        while j < len(s) and s[j].cau == NIL and covered < new.n_beats:
            covered += s[j].n_beats
            j += 1
        if covered == new.n_beats:
            return s[:k] + (new,) + s[j:]
        return s[:k] + (new,) + s[k:]
    if isinstance(op, Insert):
        _check_index(s, op.index)
        return s[: op.index] + (_check_spec(op.cau, op.n_beats),) + s[op.index :]
    if isinstance(op, Replace):
        _check_run(s, op.start, op.end)
        return s[: op.start] + (_check_spec(op.cau, op.n_beats),) + s[op.end :]
    if isinstance(op, Delete):
        _check_run(s, op.start, op.end)
        return s[: op.start] + s[op.end :]
    if isinstance(op, Move):
        _check_run(s, op.start, op.end)
        _check_index(s, op.to)
        if op.start <= op.to <= op.end:
            raise EditError(
                f"moving steps [{op.start}, {op.end}) before step {op.to} leaves them where they are; pick a position "
                "outside the run"
            )
        run = s[op.start : op.end]
        rest = s[: op.start] + s[op.end :]
        to = op.to if op.to < op.start else op.to - (op.end - op.start)
        return rest[:to] + run + rest[to:]
    if isinstance(op, Duplicate):
        _check_run(s, op.start, op.end)
        return s[: op.end] + s[op.start : op.end] + s[op.end :]
    if isinstance(op, InsertNil):
        _check_index(s, op.index)
        if op.count < 1:
            raise EditError(f"insert at least one NIL, got {op.count}")
        return s[: op.index] + (StepSpec(NIL, 1),) * op.count + s[op.index :]
    raise EditError(f"unknown edit {op!r}")


def placed_start(specs: Sequence[StepSpec], op: Place) -> int:
    """The dance beat where :class:`Place` puts its CAU: the start of the step at ``op.beat``, or ``op.beat`` past the
    end."""
    counts = [x.n_beats for x in specs]
    if op.beat >= sum(counts):
        return op.beat
    k = step_at_beat(step_start_beats(counts), counts, op.beat)
    return int(step_start_beats(counts)[k]) if k is not None else op.beat


def op_beat(specs: Sequence[StepSpec], op: Op, after: bool = False) -> int:
    """The dance beat an edit acts at in ``specs`` (the step list it applies to): where a beat cursor goes back to on
    undo.

    ``after``: for :class:`Place`, the beat just past the placed step (where the next
    placement usually goes), as after doing or redoing it.
    """
    counts = [x.n_beats for x in specs]
    starts = step_start_beats(counts)
    total = int(sum(counts))
    if isinstance(op, Place):
        b = placed_start(specs, op)
        return b + op.n_beats if after else b
    k = op.index if isinstance(op, (Insert, InsertNil)) else op.start
    return int(starts[k]) if 0 <= k < len(counts) else total


def describe(op: Op) -> str:
    """The edit in words, for history comments and the undo button."""
    if isinstance(op, Place):
        return f"place {op.cau} ({op.n_beats} beats) at beat {op.beat}"
    if isinstance(op, Insert):
        return f"insert {op.cau} ({op.n_beats} beats) at step {op.index}"
    if isinstance(op, Replace):
        what = f"step {op.start}" if op.end == op.start + 1 else f"steps {op.start}-{op.end - 1}"
        return f"replace {what} by {op.cau} ({op.n_beats} beats)"
    if isinstance(op, Delete):
        return f"delete step {op.start}" if op.end == op.start + 1 else f"delete steps {op.start}-{op.end - 1}"
    if isinstance(op, Move):
        return f"move steps {op.start}-{op.end - 1} before step {op.to}"
    if isinstance(op, Duplicate):
        return f"duplicate steps {op.start}-{op.end - 1}"
    if isinstance(op, InsertNil):
        return f"insert {op.count} NIL at step {op.index}"
    return repr(op)


# -- undo and redo ---------------------------------------------------------------------------


@dataclass(frozen=True)
class History:
    """The states of one dance being edited: ``states[cursor]`` is shown; ``ops[i]`` led from state i to i + 1.

    Immutable: every method returns a new history. An edit after an undo drops the
    redo states. ``saved`` is the step list last written to the dataset and
    ``saved_cursor`` its state, ``None`` once that state is no longer in the history.
    """

    states: tuple[Specs, ...]
    ops: tuple[Op, ...] = ()
    cursor: int = 0
    saved: Specs = ()
    saved_cursor: int | None = 0

    @classmethod
    def start(cls, specs: Sequence[StepSpec]) -> "History":
        s = tuple(specs)
        return cls((s,), (), 0, s, 0)

    @property
    def present(self) -> Specs:
        return self.states[self.cursor]

    @property
    def can_undo(self) -> bool:
        return self.cursor > 0

    @property
    def can_redo(self) -> bool:
        return self.cursor < len(self.states) - 1

    @property
    def dirty(self) -> bool:
        """The shown steps differ from the saved ones."""
        return self.present != self.saved

    def do(self, op: Op) -> "History":
        new = apply(self.present, op)
        states = self.states[: self.cursor + 1] + (new,)
        ops = self.ops[: self.cursor] + (op,)
        saved_cursor = self.saved_cursor if self.saved_cursor is not None and self.saved_cursor <= self.cursor else None
        drop = max(0, len(states) - 1 - HISTORY_DEPTH)
        if saved_cursor is not None:
            saved_cursor = saved_cursor - drop if saved_cursor >= drop else None
        return History(states[drop:], ops[drop:], len(states) - 1 - drop, self.saved, saved_cursor)

    def undo(self) -> "History":
        if not self.can_undo:
            raise EditError("nothing to undo")
        return History(self.states, self.ops, self.cursor - 1, self.saved, self.saved_cursor)

    def redo(self) -> "History":
        if not self.can_redo:
            raise EditError("nothing to redo")
        return History(self.states, self.ops, self.cursor + 1, self.saved, self.saved_cursor)

    def mark_saved(self) -> "History":
        return History(self.states, self.ops, self.cursor, self.present, self.cursor)

    def mark_saved_as(self, specs: Sequence[StepSpec]) -> "History":
        """``specs`` were written, which may be an earlier state than the one shown (a burst of kept edits, with
        edits after it that were not kept): the latest state up to the shown one that equals them is the saved one."""
        s = tuple(specs)
        at = next((i for i in range(self.cursor, -1, -1) if self.states[i] == s), None)
        return History(self.states, self.ops, self.cursor, s, at)

    @property
    def undo_label(self) -> str | None:
        return describe(self.ops[self.cursor - 1]) if self.can_undo else None

    @property
    def redo_label(self) -> str | None:
        return describe(self.ops[self.cursor]) if self.can_redo else None

    def pending_ops(self) -> tuple[Op, ...] | None:
        """The edits that lead from the saved state to the present, or ``None`` when undo went behind the save."""
        if self.saved_cursor is None or self.saved_cursor > self.cursor:
            return None
        return self.ops[self.saved_cursor : self.cursor]


# -- merging two annotators' edits ---------------------------------------------------------------


@dataclass(frozen=True)
class Rebased:
    specs: Specs
    applied: tuple[Op, ...]
    skipped: tuple[tuple[Op, str], ...]  # edits that no longer apply, with why


def rebase(theirs: Sequence[StepSpec], ops: Sequence[Op]) -> Rebased:
    """Replay my edits ``ops`` onto the revision someone else saved meanwhile.

    Edits refer to positions and beats, so each applies where it still can; an
    edit whose steps no longer exist is skipped and reported, never guessed.
    """
    s = tuple(theirs)
    done: list[Op] = []
    skipped: list[tuple[Op, str]] = []
    for op in ops:
        try:
            s = apply(s, op)
            done.append(op)
        except EditError as exc:
            skipped.append((op, str(exc)))
    return Rebased(s, tuple(done), tuple(skipped))


# -- what changed between two revisions ----------------------------------------------------------


def _label(x: StepSpec) -> str:
    return f"{x.cau}({x.n_beats})"


def diff(old: Sequence[StepSpec], new: Sequence[StepSpec]) -> list[str]:
    """The changes from ``old`` to ``new`` in words, by position in ``old`` ("replaced W-1-1(3) by W-2-1(3) at step
    4")."""
    a, b = [_label(x) for x in old], [_label(x) for x in new]
    out: list[str] = []
    for tag, i1, i2, j1, j2 in difflib.SequenceMatcher(a=a, b=b, autojunk=False).get_opcodes():
        if tag == "equal":
            continue
        where = f"step {i1}" if i2 - i1 <= 1 else f"steps {i1}-{i2 - 1}"
        if tag == "replace":
            out.append(f"replaced {' '.join(a[i1:i2])} by {' '.join(b[j1:j2])} at {where}")
        elif tag == "delete":
            out.append(f"deleted {' '.join(a[i1:i2])} at {where}")
        else:
            out.append(f"inserted {' '.join(b[j1:j2])} at step {i1}")
    return out


def diff_text(old: Sequence[StepSpec], new: Sequence[StepSpec], limit: int = 3) -> str:
    changes = diff(old, new)
    if not changes:
        return "steps unchanged"
    more = f"; and {len(changes) - limit} more" if len(changes) > limit else ""
    return "; ".join(changes[:limit]) + more


def specs_from_steps(steps: pd.DataFrame) -> Specs:
    """Step rows (sorted by position) as specs."""
    return tuple(StepSpec(str(c), int(n)) for c, n in zip(steps["cau"], steps["n_beats"]))


# -- warnings while editing ---------------------------------------------------------------------


@dataclass(frozen=True)
class EditWarning:
    position: int | None  # the step concerned; None for the whole dance
    code: str
    message: str


@dataclass(frozen=True)
class Library:
    """What the checks need to know about the CAUs: type, beats, and the beats of their clips."""

    cau_type: dict[str, str | None] = field(default_factory=dict)  # CAU -> dance type (None: any)
    cau_kind: dict[str, str] = field(default_factory=dict)
    cau_beats: dict[str, int | None] = field(default_factory=dict)
    clip_beats: dict[str, tuple[int | None, ...]] = field(default_factory=dict)  # CAU -> beats of each of its clips

    @classmethod
    def from_tables(cls, caus: pd.DataFrame, clips: pd.DataFrame, c3d_files: pd.DataFrame | None = None) -> "Library":
        stored = None if c3d_files is None else set(c3d_files.loc[c3d_files["sha256"].notna(), "c3d_id"])
        cb: dict[str, list[int | None]] = {}
        for r in clips.itertuples():
            if stored is not None and r.c3d_id not in stored:
                continue  # a clip whose C3D file is absent shows no motion
            cb.setdefault(str(r.cau), []).append(None if pd.isna(r.n_beats) else int(r.n_beats))
        return cls(
            {str(c): (None if pd.isna(t) else str(t)) for c, t in zip(caus["cau"], caus["dance_type"])},
            {str(c): str(k) for c, k in zip(caus["cau"], caus["kind"])},
            {str(c): (None if pd.isna(n) else int(n)) for c, n in zip(caus["cau"], caus["n_beats"])},
            {k: tuple(v) for k, v in cb.items()},
        )


def check_sequence(
    specs: Sequence[StepSpec],
    dance_type: str,
    lib: Library,
    *,
    beat_times_s: np.ndarray | None = None,
    audio_duration_s: float | None = None,
) -> list[EditWarning]:
    """What a reviewer would flag in this step list, as you edit.

    ``beat_times_s`` (len(budget) + 1,) are the times of the dance's beats on the
    grid [s], used to tell where steps end against ``audio_duration_s``.
    """
    out: list[EditWarning] = []
    for i, s in enumerate(specs):
        kind = lib.cau_kind.get(s.cau)
        if kind is None:
            out.append(EditWarning(i, "unknown_cau", f"step {i}: {s.cau} is not in the CAU library"))
            continue
        t = lib.cau_type.get(s.cau)
        if t is not None and t != dance_type:
            out.append(EditWarning(i, "wrong_type", f"step {i}: {s.cau} is a {t} CAU in a {dance_type} dance"))
        if kind == "motion":
            clips = lib.clip_beats.get(s.cau, ())
            if not clips:
                out.append(
                    EditWarning(
                        i, "no_mocap", f"step {i}: {s.cau} has no motion-capture clip; the preview holds the pose there"
                    )
                )
            elif all(b is not None and b != s.n_beats for b in clips):
                out.append(
                    EditWarning(
                        i,
                        "clip_beats",
                        f"step {i}: {s.cau} lasts {s.n_beats} beats here but its clip lasts "
                        f"{'/'.join(str(b) for b in clips)}",
                    )
                )
        nominal = lib.cau_beats.get(s.cau)
        if (
            kind == "motion"
            and nominal is not None
            and nominal != s.n_beats
            and not (lib.clip_beats.get(s.cau) and any(b == s.n_beats for b in lib.clip_beats[s.cau]))
        ):
            out.append(
                EditWarning(i, "cau_beats", f"step {i}: {s.cau} lasts {s.n_beats} beats here, {nominal} in the library")
            )
    if beat_times_s is not None and audio_duration_s is not None and specs:
        starts = step_start_beats([s.n_beats for s in specs])
        ends = np.asarray(beat_times_s, dtype=float)[starts + np.array([s.n_beats for s in specs])]
        over = np.flatnonzero(ends > audio_duration_s + 1e-6)
        if over.size:
            k = int(over[0])
            out.append(
                EditWarning(
                    k,
                    "beyond_audio",
                    f"steps from {k} on end after the audio ({float(ends[-1]):.2f} s > {audio_duration_s:.2f} s)",
                )
            )
    return out
