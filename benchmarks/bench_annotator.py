"""Annotator server time per interaction, first load of a 5-minute track, and memory with the real release.

Targets: place a CAU, undo and save < 300 ms each; first load of the Annotate page
for a 5-minute track whose features are cached < 2 s; app memory with the real
release loaded < 1 GB.

Times are the Streamlit script runs measured in-process with ``streamlit.testing``
(AppTest): the server's share of an interaction, without the browser's drawing.
The 5-minute track is synthesised (the demo's Waltz generator, 300 s) and its
features are computed once before timing (cached afterwards, as in use).
Memory is the peak RSS of a fresh process that opens the release's Tracks and
Annotate pages.

Run: python benchmarks/bench_annotator.py [--release ../shared/choreonet] [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
APP = str(REPO / "annotator" / "app.py")


def five_minute_dataset(root: Path):
    import soundfile as sf

    from dataset.annotation import new_dance
    from dataset.choreography import StepSpec
    from dataset.demo import DEMO_TRACKS, build_demo, synth_audio
    from dataset.music.pipeline import load_grid, run_features
    from dataset.tracks import add_track

    ds = build_demo(root)
    t = replace(DEMO_TRACKS[0], track_id="long-waltz", title="Long Waltz (5 min)", duration_s=300.0)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "long-waltz.wav"
        sf.write(p, synth_audio(t), 22050, subtype="PCM_16")
        add_track(ds, p, "W", title=t.title, track_id=t.track_id)
    t0 = time.perf_counter()
    run_features(ds, ["long-waltz"], workers=1)
    print(f"features of the 5-minute track (once, then cached): {time.perf_counter() - t0:.1f} s")
    _, grid = load_grid(ds, "long-waltz")
    specs = [StepSpec("NIL", 1)] + [StepSpec(c, n) for c, n in [("W-0-1", 6), ("W-1-1", 3), ("W-2-1", 3), ("W-3-1", 6), ("W-4-1", 3)] * 12]
    new_dance(ds, "long-waltz", "bench", grid.times_s, 4, specs)
    return ds


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return 1000.0 * (time.perf_counter() - t0)


def interactions(ds_root: Path, repeat: int) -> dict[str, float]:
    from streamlit.testing.v1 import AppTest

    sys.argv = ["app.py", str(ds_root)]
    at = AppTest.from_file(APP, default_timeout=120)
    out: dict[str, float] = {}
    at.run()
    at.switch_page("screens/annotate.py").run()
    at.sidebar.text_input(key="annotator").input("bench").run()
    out["first load of a 5-minute track (features cached) [ms]"] = timed(lambda: at.selectbox(key="track").select("long-waltz").run())
    if at.exception:
        raise SystemExit(f"the app failed: {[e.message for e in at.exception]}")
    at.selectbox(key="palette_cau").select("W-2-1").run()
    place, undo, save, rerun = [], [], [], []
    for _ in range(repeat):
        place.append(timed(lambda: at.button(key="btn_place").click().run()))  # autosave on: place + save
        undo.append(timed(lambda: at.button(key="btn_undo").click().run()))
        rerun.append(timed(lambda: at.run()))
    at.sidebar.toggle(key="autosave").set_value(False).run()
    for _ in range(repeat):
        at.button(key="btn_nil").click().run()
        save.append(timed(lambda: at.button(key="btn_save").click().run()))
    if at.exception:
        raise SystemExit(f"the app failed: {[e.message for e in at.exception]}")
    out["place a CAU, with autosave [ms]"] = statistics.median(place)
    out["undo, with autosave [ms]"] = statistics.median(undo)
    out["save a draft [ms]"] = statistics.median(save)
    out["rerun with nothing changed [ms]"] = statistics.median(rerun)
    return out


def memory_child(release_ds: str) -> None:
    """In a fresh process: open the release's Tracks and Annotate pages, print the peak RSS."""
    from streamlit.testing.v1 import AppTest

    sys.argv = ["app.py", release_ds]
    at = AppTest.from_file(APP, default_timeout=300)
    at.run()
    at.switch_page("screens/annotate.py").run()
    for track in ("W-1", "T-7", "C-1"):
        at.selectbox(key="track").select(track).run()
    if at.exception:
        raise SystemExit(f"the app failed: {[e.message for e in at.exception]}")
    # VmHWM, not getrusage: ru_maxrss of an exec'd child keeps the parent's peak from before the fork.
    hwm_kb = next(int(line.split()[1]) for line in Path("/proc/self/status").read_text().splitlines() if line.startswith("VmHWM:"))
    print(json.dumps({"peak_rss_mb": hwm_kb / 1024}))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--release", default=os.environ.get("CHOREONET_RELEASE", str(REPO.parent / "shared" / "choreonet")))
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--memory-child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.memory_child:
        memory_child(a.memory_child)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        ds = five_minute_dataset(Path(tmp) / "ds")
        figures = interactions(ds.root, a.repeat)
        if Path(a.release, "choreography").is_dir():
            from dataset.recipes.choreonet import import_release

            rel = Path(tmp) / "release"
            import_release(Path(a.release), rel)
            got = subprocess.run([sys.executable, __file__, "--memory-child", str(rel)], capture_output=True, text=True, check=True)
            figures["app peak memory with the real release [MB]"] = json.loads(got.stdout.strip().splitlines()[-1])["peak_rss_mb"]
        else:
            print(f"real release not found at {a.release}: memory not measured")
    targets = {"first load": 2000.0, "place": 300.0, "undo": 300.0, "save": 300.0, "memory": 1024.0}
    for k, v in figures.items():
        target = next((t for name, t in targets.items() if name in k), None)
        verdict = "" if target is None else ("  ok" if v < target else f"  OVER the target of {target:g}")
        print(f"{k:55} {v:8.0f}{verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
