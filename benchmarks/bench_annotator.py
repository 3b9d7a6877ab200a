"""Annotator: click to updated figure in Chromium, server time per interaction, first load of a 5-minute track, memory.

Targets: in Chromium, from a click to the figure showing its result (place a CAU,
undo, select a step on the figure) p95 < 500 ms, and the first load of the
Annotate page for a 5-minute track whose features are cached < 2 s; server time of
place, undo and save < 300 ms each; app memory with the real release < 1 GB.

Browser figures: the app runs as a server (``streamlit run``) and Debian's
Chromium, driven by Playwright, clicks the page's own buttons and figure; the
clock stops when the figure in the page holds the new state (the steps' bars,
or the beat cursor's line), so the figure's drawing is included. The first
load is timed in a tab opened after one earlier visit in the same browser
profile (its cache warm), and beside it the same for a page of one heading and
one three-point chart (``floor_app.py``): Streamlit's own cost with its plotly
chart, below which no page of the app can load; their ratio is printed.

Times are the Streamlit script runs measured in-process with ``streamlit.testing``
(AppTest): the server's share of an interaction, without the browser's drawing.
The 5-minute track is synthesised (the demo's Waltz generator, 300 s) and its
features are computed once before timing (cached afterwards, as in use).
Memory is the peak RSS of a fresh process that opens the release's Tracks and
Annotate pages.

Run: python benchmarks/bench_annotator.py [--release ../shared/choreonet] [--repeat 5] [--clicks 20] [--no-browser]
[--no-memory]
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

    from choreo.dataset.annotation import new_dance
    from choreo.dataset.choreography import StepSpec
    from choreo.dataset.demo import DEMO_TRACKS, build_demo, synth_audio
    from choreo.dataset.music.pipeline import load_grid, run_features
    from choreo.dataset.tracks import add_track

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
    specs = [StepSpec("NIL", 1)] + [
        StepSpec(c, n) for c, n in [("W-0-1", 6), ("W-1-1", 3), ("W-2-1", 3), ("W-3-1", 6), ("W-4-1", 3)] * 12
    ]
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
    out["first load of a 5-minute track (features cached) [ms]"] = timed(
        lambda: at.selectbox(key="track").select("long-waltz").run()
    )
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


FIGURE_JS = """() => [...document.querySelectorAll('.js-plotly-plot')]
  .find(g => g.data && g.data.some(d => d.name === 'CAU steps'))"""
BARS_JS = (
    "(n) => { const g = ("
    + FIGURE_JS
    + ")(); return !!g && !!g._fullData && g._fullData.find(d => d.name === 'CAU steps').x.length === n; }"
)
CURSOR_JS = (
    "(x) => { const g = ("
    + FIGURE_JS
    + ")(); return !!g && (g.layout.shapes || []).some(s => Math.abs(s.x0 - x) < 1e-6); }"
)
STEP_XY_JS = (
    """(i) => {
  const g = ("""
    + FIGURE_JS
    + """)(), k = g.data.findIndex(d => d.name === 'CAU steps'), tr = g._fullData[k];
  const xa = g._fullLayout[tr.xaxis.replace('x', 'xaxis')], ya = g._fullLayout[tr.yaxis.replace('y', 'yaxis')];
  const r = g.getBoundingClientRect();
  // a quarter into the block: its middle can be a beat mark, which a click would pick instead
  return [r.left + xa._offset + xa.l2p(tr.base[i] + tr.x[i] / 4), r.top + ya._offset + ya.d2p('steps'), tr.base[i]];
}"""
)


def percentile(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))]


def browser_figures(ds_root: Path, cid: str, n_steps: int, clicks: int) -> dict[str, float]:
    """Click to updated figure in Chromium [ms]: first load, place, undo, select a step on the figure."""
    import shutil

    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    server, url = serve(APP, str(ds_root))
    floor_server, floor_url = serve(str(FLOOR_APP))
    out: dict[str, float] = {}
    try:
        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=chromium, headless=True, args=["--no-sandbox", "--disable-gpu"])
            out["browser: first load of a page with one small chart, Streamlit's floor [ms]"] = first_load(
                b, floor_url, PLOT_JS, None
            )
            annotate = f"{url}/annotate?annotator=bench&track=long-waltz&dance={cid}"
            out["browser: first load of a 5-minute track [ms]"] = first_load(b, annotate, BARS_JS, n_steps)
            page = b.new_page(viewport={"width": 1500, "height": 1600})
            page.set_default_timeout(60_000)
            page.goto(annotate)
            page.wait_for_function(BARS_JS, arg=n_steps)
            page.wait_for_selector('[data-testid="stApp"][data-test-script-state="notRunning"]')
            place, undo, select = [], [], []
            n = n_steps
            for i in range(clicks):
                t0 = time.perf_counter()
                page.locator(".st-key-btn_place button").first.click()
                page.wait_for_function(BARS_JS, arg=n + 1)
                place.append(1000.0 * (time.perf_counter() - t0))
                page.wait_for_selector('[data-testid="stApp"][data-test-script-state="notRunning"]')
                t0 = time.perf_counter()
                page.locator(".st-key-btn_undo button").first.click()
                page.wait_for_function(BARS_JS, arg=n)
                undo.append(1000.0 * (time.perf_counter() - t0))
                page.wait_for_selector('[data-testid="stApp"][data-test-script-state="notRunning"]')
                x, y, start_s = page.evaluate(STEP_XY_JS, 1 + (i % 3))
                t0 = time.perf_counter()
                page.mouse.click(x, y)
                page.wait_for_function(CURSOR_JS, arg=start_s)
                select.append(1000.0 * (time.perf_counter() - t0))
                page.wait_for_selector('[data-testid="stApp"][data-test-script-state="notRunning"]')
            b.close()
        for name, xs in (("place", place), ("undo", undo), ("select", select)):  # the spread, not only two quantiles
            print(f"browser {name}, every click [ms]: " + " ".join(f"{x:.0f}" for x in xs))
        for name, xs in (("place a CAU", place), ("undo", undo), ("select a step on the figure", select)):
            out[f"browser: {name}, click to updated figure, p50 [ms]"] = statistics.median(xs)
            out[f"browser: {name}, click to updated figure, p95 [ms]"] = percentile(xs, 95)
    finally:
        for p in (server, floor_server):
            p.terminate()
            p.wait(10)
    if "browser: first load of a 5-minute track [ms]" in out:
        out["browser: first load, 5-minute track / Streamlit's floor [ratio]"] = (
            out["browser: first load of a 5-minute track [ms]"]
            / out["browser: first load of a page with one small chart, Streamlit's floor [ms]"]
        )
    return out


# The baseline for the first load: what Streamlit and its plotly chart cost before any of the app's own work. A
# page of one heading and one three-point chart, served and loaded the same way as the Annotate page.
FLOOR_APP = Path(__file__).with_name("floor_app.py")
PLOT_JS = "() => { const g = document.querySelector('.js-plotly-plot'); return !!g && !!g._fullData; }"


def serve(app: str, *args: str) -> tuple[subprocess.Popen, str]:
    """``streamlit run app -- args`` on a free local port, once it answers its health check."""
    import socket
    import urllib.request

    from choreo.annotator.launch import streamlit_command

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    server = subprocess.Popen(
        streamlit_command(app, list(args), port, server_fileWatcherType="none"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    for _ in range(200):
        try:
            with urllib.request.urlopen(f"{url}/_stcore/health", timeout=2):
                break
        except OSError:
            time.sleep(0.3)
    return server, url


def first_load(browser, url: str, ready_js: str, arg) -> float:
    """Milliseconds from opening ``url`` in a new tab to ``ready_js`` holding, after one warm-up visit (the
    browser's cache and the server's warm, as for a person who opens the page again)."""
    ctx = browser.new_context(viewport={"width": 1500, "height": 1600})
    for _ in ("warm-up", "measured"):
        page = ctx.new_page()
        page.set_default_timeout(60_000)
        t0 = time.perf_counter()
        page.goto(url)
        page.wait_for_function(ready_js, arg=arg)
        ms = 1000.0 * (time.perf_counter() - t0)
        page.close()
    ctx.close()
    return ms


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
    hwm_kb = next(
        int(line.split()[1]) for line in Path("/proc/self/status").read_text().splitlines() if line.startswith("VmHWM:")
    )
    print(json.dumps({"peak_rss_mb": hwm_kb / 1024}))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--release", default=os.environ.get("CHOREONET_RELEASE", str(REPO.parent / "shared" / "choreonet")))
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--clicks", type=int, default=20, help="browser clicks per interaction")
    ap.add_argument("--no-browser", action="store_true", help="skip the Chromium figures")
    ap.add_argument("--no-memory", action="store_true", help="skip the peak memory with the real release")
    ap.add_argument("--memory-child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.memory_child:
        memory_child(a.memory_child)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        ds = five_minute_dataset(Path(tmp) / "ds")
        figures: dict[str, float] = {}
        if not a.no_browser:
            from choreo.dataset.choreography import latest, steps_of

            ch = latest(ds.read("choreographies"))
            cid = str(ch[ch["track_id"] == "long-waltz"].iloc[0]["choreography_id"])
            n_steps = len(steps_of(ds.read("steps"), cid, 1))
            figures.update(browser_figures(ds.root, cid, n_steps, a.clicks))
            print(json.dumps(figures), flush=True)  # shown at once: the steps below take minutes
        figures.update(interactions(ds.root, a.repeat))
        if a.no_memory:
            pass
        elif Path(a.release, "choreography").is_dir():
            from choreo.dataset.recipes.choreonet import import_release

            rel = Path(tmp) / "release"
            import_release(Path(a.release), rel)
            got = subprocess.run(
                [sys.executable, __file__, "--memory-child", str(rel)], capture_output=True, text=True, check=True
            )
            figures["app peak memory with the real release [MB]"] = json.loads(got.stdout.strip().splitlines()[-1])[
                "peak_rss_mb"
            ]
        else:
            print(f"real release not found at {a.release}: memory not measured")
    load = os.getloadavg()[0]
    print(
        f"load average while measuring: {load:.1f} on {os.cpu_count()} CPUs"
        + ("  (not a quiet machine: figures are inflated)" if load > 1.0 else "")
    )
    targets = {
        "floor": None,
        "ratio": None,
        "first load": 2000.0,
        "p95": 500.0,
        "p50": None,
        "place": 300.0,
        "undo": 300.0,
        "save": 300.0,
        "memory": 1024.0,
    }
    for k, v in figures.items():
        target = next((t for name, t in targets.items() if name in k), None)
        verdict = "" if target is None else ("  ok" if v < target else f"  OVER the target of {target:g}")
        print(f"{k:72} {v:8.2f}{verdict}" if k.endswith("[ratio]") else f"{k:72} {v:8.0f}{verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
