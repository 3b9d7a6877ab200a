"""Annotator: click to updated figure in Chromium, server time per interaction, first load of a 5-minute track, memory.

Targets: in Chromium, in the steps lane, from a key or a click to the change on screen
(place a CAU by P, undo by Ctrl+Z, select a step by a click) p95 < 50 ms and the
edit acknowledged by the server p95 < 300 ms; the first load of the Annotate page for a
5-minute track whose features are cached < 2 s and <= 1.3x Streamlit's floor; server
time of place, undo and save < 300 ms each; app memory with the real release < 1 GB.
The browser figures are measured again with two busy processes beside (``--load``).

Browser figures: the app runs as a server (``streamlit run``) and Debian's
Chromium, driven by Playwright, presses keys and clicks in the steps lane; the
lane's own clocks give the time from the input event to the animation frame that
shows its result, and from an edit's send to the lane holding the server's answer. The first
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
[--no-memory] [--load 2]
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


# The Edit view's steps lane (annotator/assets/lane.js) keeps its own clocks: ``paints``, from a key or a press to
# the frame that shows what it did, and ``timings``, each edit's send and acknowledgement by the server.
LANE_READY_JS = (
    "(n) => { const L = window.__choreoLane; return !!L && !!L.d && L.box.isConnected && L.d.can"
    " && L.steps().length === n && !L.queue.length; }"
)
LANE_IDLE_JS = (
    "(n) => { const L = window.__choreoLane; return !!L && L.steps().length === n && !L.queue.length"
    " && L.d.steps.length === n; }"
)
LANE_CLOCKS_JS = (
    "() => ({paints: window.__choreoLane.paints.slice(), acks: window.__choreoLane.timings.map(t => t[2] - t[1])})"
)
STEP_XY_JS = """(i) => {
  const L = window.__choreoLane; L.box.scrollIntoView({block: 'center'});
  const e = L.layer.querySelector('[data-i="' + i + '"]'), r = e.getBoundingClientRect();
  return [r.left + Math.min(12, r.width / 3), r.top + r.height / 2];
}"""


def percentile(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))]


def browser_figures(ds_root: Path, cid: str, n_steps: int, clicks: int, tag: str = "") -> dict[str, float]:
    """In Chromium [ms]: first load of Annotate against Streamlit's floor; for place (P), undo (Ctrl+Z) and select
    (a click on a step) in the steps lane, input to the frame that shows the change, and the edit's acknowledgement
    by the server (send to the lane holding the server's answer)."""
    import shutil

    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    server, url = serve(APP, str(ds_root))
    floor_server, floor_url = serve(str(FLOOR_APP))
    out: dict[str, float] = {}
    try:
        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=chromium, headless=True, args=["--no-sandbox", "--disable-gpu"])
            out[f"browser{tag}: first load of a page with one small chart, Streamlit's floor [ms]"] = first_load(
                b, floor_url, PLOT_JS, None
            )
            annotate = f"{url}/annotate?annotator=bench&track=long-waltz&dance={cid}"
            out[f"browser{tag}: first load of a 5-minute track [ms]"] = first_load(b, annotate, LANE_READY_JS, n_steps)
            page = b.new_page(viewport={"width": 1500, "height": 1600})
            page.set_default_timeout(60_000)
            page.goto(annotate)
            page.wait_for_function(LANE_READY_JS, arg=n_steps)
            page.mouse.click(5, 5)
            paints: dict[str, list[float]] = {"place": [], "undo": [], "select": []}
            acks: list[float] = []
            n = n_steps
            for i in range(clicks):
                for what, act, want in (
                    ("place", lambda: page.keyboard.press("p"), n + 1),
                    ("undo", lambda: page.keyboard.press("Control+z"), n),
                ):
                    k = len(page.evaluate(LANE_CLOCKS_JS)["paints"])
                    act()
                    page.wait_for_function(LANE_IDLE_JS, arg=want)
                    clocks = page.evaluate(LANE_CLOCKS_JS)
                    paints[what] += clocks["paints"][k : k + 1]
                    acks.append(clocks["acks"][-1])
                k = len(page.evaluate(LANE_CLOCKS_JS)["paints"])
                page.mouse.click(*page.evaluate(STEP_XY_JS, 1 + (i % 3)))
                page.wait_for_function(f"() => window.__choreoLane.paints.length > {k}")
                paints["select"] += page.evaluate(LANE_CLOCKS_JS)["paints"][k : k + 1]
                page.wait_for_selector('[data-testid="stApp"][data-test-script-state="notRunning"]')
            b.close()
        for name, xs in (*paints.items(), ("acknowledged", acks)):  # the spread, not only two quantiles
            print(f"browser{tag} {name}, every edit [ms]: " + " ".join(f"{x:.0f}" for x in xs))
        for name, xs in paints.items():
            out[f"browser{tag}: {name} in the lane, input to change on screen, p50 [ms]"] = statistics.median(xs)
            out[f"browser{tag}: {name} in the lane, input to change on screen, p95 [ms]"] = percentile(xs, 95)
        out[f"browser{tag}: edit acknowledged by the server, p50 [ms]"] = statistics.median(acks)
        out[f"browser{tag}: edit acknowledged by the server, p95 [ms]"] = percentile(acks, 95)
    finally:
        for p in (server, floor_server):
            p.terminate()
            p.wait(10)
    first, floor = (
        f"browser{tag}: first load of a 5-minute track [ms]",
        f"browser{tag}: first load of a page with one small chart, Streamlit's floor [ms]",
    )
    if first in out:
        out[f"browser{tag}: first load, 5-minute track / Streamlit's floor [ratio]"] = out[first] / out[floor]
    return out


def busy_load(n: int) -> list[subprocess.Popen]:
    """``n`` processes that keep a CPU busy each: the app measured again as on a machine that also extracts
    features or trains a model."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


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
    ap.add_argument("--load", type=int, default=2, help="busy processes for the figures under load (0: none)")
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
            if a.load:
                busy = busy_load(a.load)
                try:
                    figures.update(browser_figures(ds.root, cid, n_steps, a.clicks, f" (+{a.load} busy processes)"))
                finally:
                    for p in busy:
                        p.kill()
                print(json.dumps(figures), flush=True)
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
        "first load, 5-minute track / Streamlit": 1.3,
        "floor": None,
        "first load": 2000.0,
        "change on screen, p95": 50.0,
        "acknowledged by the server, p95": 300.0,
        "p50": None,
        "place": 300.0,
        "undo": 300.0,
        "save": 300.0,
        "memory": 1024.0,
    }
    for k, v in figures.items():
        target = next((t for name, t in targets.items() if name in k), None)
        verdict = "" if target is None else ("  ok" if v <= target else f"  OVER the target of {target:g}")
        print(f"{k:72} {v:8.2f}{verdict}" if k.endswith("[ratio]") else f"{k:72} {v:8.0f}{verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
