"""The seeded fuzz run in CI: no internal error, no hang, nothing read or written outside."""

from __future__ import annotations

import os

import fuzzlib
import pytest

N_CASES = int(os.environ.get("CHOREO_FUZZ_CASES", "40"))  # about a minute; the script runs more


@pytest.mark.slow
def test_fuzz_run(release, tmp_path, capsys):
    figures = fuzzlib.run(N_CASES, seed=20261214, work=tmp_path)
    with capsys.disabled():
        print(f"\nfuzz (seed 20261214): {figures.line()}")
        for p in figures.problems:
            print("  " + p)
    assert figures.cases == N_CASES
    assert figures.refusals > N_CASES // 4  # the mutations do reach the checks
    assert (figures.exit4, figures.hangs, figures.outside) == (0, 0, 0), figures.problems
