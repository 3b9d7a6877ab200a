"""The state of the house, measured: the largest module of the app, the fast test lane's time, the type checker's
result and the documentation build.

Targets: no module of the app (``annotator/``) over about 500 lines; the fast lane (``pytest -m "not slow and not
browser"``) under 3 minutes on a 2-core machine; mypy clean with the project's configuration; ``mkdocs build --strict``
without warnings. Each part prints one line; ``--skip-lane`` leaves out the lane (it is the slow part).
Run: python benchmarks/bench_house.py [--skip-lane] [--format json]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
APP_MODULE_LINES_TARGET = 500
FAST_LANE_TARGET_S = 180.0


def app_modules() -> dict:
    """Line counts of every module of the app, the largest first."""
    counts = {
        str(p.relative_to(REPO)): sum(1 for _ in p.open(encoding="utf-8"))
        for p in sorted((REPO / "annotator").rglob("*.py"))
        if "__pycache__" not in p.parts
    }
    largest = max(counts, key=counts.__getitem__)
    top = dict(sorted(counts.items(), key=lambda kv: -kv[1])[:5])
    return {"largest": largest, "lines": counts[largest], "target": APP_MODULE_LINES_TARGET, "top5": top}


def fast_lane() -> dict:
    """The fast lane, timed from the command's start to its end (collection and the release import included)."""
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-m", "not slow and not browser"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    wall_s = time.perf_counter() - t0
    # pytest's last line: "=== 512 passed, 3 skipped, 240 deselected in 150.2s ==="
    tail = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else r.stderr[-300:]
    counts = {k: int(n) for n, k in re.findall(r"(\d+) (passed|failed|skipped|deselected|errors?)", tail)}
    return {"wall_s": round(wall_s, 1), "target_s": FAST_LANE_TARGET_S, "exit": r.returncode, "counts": counts}


def type_check() -> dict:
    """mypy with the configuration in pyproject.toml (what it checks is listed there)."""
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "mypy"], cwd=REPO, capture_output=True, text=True)
    last = (r.stdout.strip().splitlines() or [r.stderr.strip()])[-1]
    return {"exit": r.returncode, "summary": last, "wall_s": round(time.perf_counter() - t0, 1)}


def docs_build() -> dict:
    """``mkdocs build --strict`` into a temporary folder: any warning (a broken link, a missing page) fails it."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        r = subprocess.run(
            [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", out],
            cwd=REPO,
            capture_output=True,
            text=True,
        )
        pages = sum(1 for _ in Path(out).rglob("*.html"))
    problems = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()][-5:]
    return {"exit": r.returncode, "pages": pages, "wall_s": round(time.perf_counter() - t0, 1), "last_lines": problems}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--skip-lane", action="store_true", help="leave out the fast lane's timing")
    ap.add_argument("--format", choices=("text", "json"), default="text")
    a = ap.parse_args()
    out = {"app": app_modules(), "types": type_check(), "docs": docs_build()}
    if not a.skip_lane:
        out["fast_lane"] = fast_lane()
    out["load_average"] = list(os.getloadavg())
    if a.format == "json":
        print(json.dumps(out, indent=2))
        return 0
    app, ty, docs = out["app"], out["types"], out["docs"]
    # timings on a shared machine mean little without the load they were taken under
    print(f"load average (1, 5, 15 min) at the end: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"largest app module: {app['largest']} {app['lines']} lines (target <= ~{app['target']})")
    print(f"type checker (mypy): exit {ty['exit']}, {ty['summary']} ({ty['wall_s']} s)")
    print(f"mkdocs build --strict: exit {docs['exit']}, {docs['pages']} pages ({docs['wall_s']} s)")
    for line in docs["last_lines"] if docs["exit"] else []:
        print(f"  {line}")
    if "fast_lane" in out:
        lane = out["fast_lane"]
        print(
            f"fast lane (-m 'not slow and not browser'): {lane['wall_s']} s (target < {lane['target_s']:.0f} s), "
            f"exit {lane['exit']}, {lane['counts']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
