"""Import the real ChoreoNet release (no feature extraction), then re-import and export it.

Target: first import < 30 s. Run: python benchmarks/bench_import.py [SRC]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from choreo.dataset.recipes.choreonet import export_release, import_release
from choreo.dataset.store import Dataset
from choreo.dataset.validate import summary_line, validate

SRC = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1].parent / "shared" / "choreonet"


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        dst = Path(tmp) / "ds"
        t = time.perf_counter()
        s = import_release(SRC, dst)
        first = time.perf_counter() - t
        print(s.as_text())
        print(
            f"import (audio decoded to verify lengths): {first:.2f} s (target < 30 s: "
            f"{'met' if first < 30 else 'MISSED'})"
        )
        t = time.perf_counter()
        import_release(SRC, dst)
        print(f"re-import (nothing to do): {time.perf_counter() - t:.2f} s")
        t = time.perf_counter()
        rep = validate(Dataset.open(dst))
        print(f"validate with file checks and audio decoding: {time.perf_counter() - t:.2f} s; {summary_line(rep)}")
        t = time.perf_counter()
        n = export_release(Dataset.open(dst), Path(tmp) / "out")
        print(f"export: {time.perf_counter() - t:.2f} s ({n})")


if __name__ == "__main__":
    main()
