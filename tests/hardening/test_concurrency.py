"""Two writers on the same track at once: no update is lost (read-modify-write under the lock, or a conflict)."""

from __future__ import annotations

import multiprocessing as mp

import pytest

from choreo.dataset.music import grid as g
from choreo.dataset.music.pipeline import load_grid, save_corrected_grid
from choreo.dataset.store import ConflictError

N_PER_WRITER = 12


def _writer(root: str, times: list[float], rcs) -> None:
    import contextlib
    import io

    from choreo.cli import main

    out = []
    for t in times:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            out.append(main(["grid", root, "demo-waltz", "insert", f"{t:.3f}"]))
    rcs.extend(out)


def run_two_grid_writers(root, n_per_writer: int = N_PER_WRITER) -> dict[str, int]:
    """Two processes each insert ``n_per_writer`` beats into one track's grid at the same time."""
    _, before = load_grid_from(root)
    # a beat 0.3 s after each of the first beats: never within 1 ms of another beat
    times = [float(t) + 0.3 for t in before.times_s[: 2 * n_per_writer]]
    ctx = mp.get_context("fork")
    with ctx.Manager() as manager:
        rcs = manager.list()
        procs = [ctx.Process(target=_writer, args=(str(root), times[k::2], rcs)) for k in (0, 1)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(300)
        codes = list(rcs)
    _, after = load_grid_from(root)
    ok = sum(c == 0 for c in codes)
    return {
        "commands": len(codes),
        "exit_0": ok,
        "exit_3": sum(c == 3 for c in codes),
        "other_exit": sum(c not in (0, 3) for c in codes),
        "beats_before": len(before),
        "beats_after": len(after),
        "lost_updates": len(before) + ok - len(after),
    }


def load_grid_from(root):
    from choreo.dataset.store import Dataset

    return load_grid(Dataset.open(root), "demo-waltz")


def test_two_grid_writers_lose_no_update(demo, capsys):
    res = run_two_grid_writers(demo.root)
    with capsys.disabled():
        print(
            f"\nconcurrency: 2 writers x {N_PER_WRITER} 'choreo grid insert' on one track: "
            + ", ".join(f"{k} {v}" for k, v in res.items())
        )
    assert res["commands"] == 2 * N_PER_WRITER
    assert res["other_exit"] == 0
    assert res["lost_updates"] == 0
    assert res["beats_after"] == res["beats_before"] + res["exit_0"] == 60 + 24


def test_a_save_built_on_an_older_grid_is_a_conflict(demo):
    """The app's grid save names the grid its candidate was built on."""
    _, base = load_grid(demo, "demo-waltz")
    mine = g.insert_beat(base, float(base.times_s[3]) + 0.2)
    theirs = g.insert_beat(base, float(base.times_s[5]) + 0.2)
    save_corrected_grid(demo, "demo-waltz", theirs, expected=base)
    rev = demo.manifest().revision
    with pytest.raises(ConflictError, match="changed since it was loaded"):
        save_corrected_grid(demo, "demo-waltz", mine, expected=base)
    assert demo.manifest().revision == rev
    assert load_grid(demo, "demo-waltz")[1].equals(theirs)
