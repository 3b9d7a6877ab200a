"""Writers killed at random points: the last committed revision stays intact and the next writer succeeds."""

from __future__ import annotations

import os

import crashlib
import pytest

N_KILLS = int(os.environ.get("CHOREO_CRASH_KILLS", "20"))


@pytest.mark.slow
def test_kill_writers_at_random_points(release, tmp_path, capsys):
    f = crashlib.run(N_KILLS, seed=20261214, work=tmp_path)
    with capsys.disabled():
        print(f"\ncrash (seed 20261214): {f.line()}")
        for p in f.problems:
            print("  " + p)
    assert f.kills == N_KILLS
    assert f.killed_mid_write > N_KILLS // 2  # most kills land inside the write
    assert f.intact == N_KILLS and f.next_writer_ok == N_KILLS, f.problems
    assert f.stray_tmp_after_next == 0, f.problems
