"""The suggestion strip's latency: server time from a key to the new strip, and a key to the figure in Chromium.

Target: server time from a strip key to the new strip < 150 ms.

Three figures, on a copy of the real release (its grammar and passages, a real track's features):

* **model** [ms]: the strip's own work per cursor position, :func:`choreo.annotator.suggestions.context` and
  :func:`~choreo.annotator.suggestions.strip` (9 suggestions and a 9-step continuation), at every step of every
  dance of the release, in-process; with ``--run RUN`` the same for a trained run beside the grammar.
* **server** [ms]: a strip key's whole Streamlit run measured in-process with ``streamlit.testing`` (AppTest): the
  click's edit (autosave on), the page and the new strip; beside it the same run for the Place button (the page's
  cost without choosing from the strip) and the strip's share of the run (its :func:`compute_strip` timed inside).
  AppTest runs the whole page where the browser reruns only the Edit fragment, so this is an upper bound.
* **browser** [ms]: in Debian's Chromium (Playwright), from pressing key 1 to the figure holding the new step, and
  the same for pressing P (Place): key-to-figure, drawing included.

The dance is a new one on a release Waltz track with features, started on the track's fourth beat.

Run: python benchmarks/bench_suggest.py [--release ../shared/choreonet] [--dataset DS] [--run RUN] [--repeat 20]
[--no-browser]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from bench_annotator import APP, BARS_JS, percentile, serve  # noqa: E402


def pick_track(ds) -> str:
    """A Waltz track of the release with features and the most beats."""
    from choreo.baselines.cau.data import tracks_with_features
    from choreo.dataset.music.pipeline import load_grid

    t = ds.read_tables(["tracks"])["tracks"]
    have = tracks_with_features(ds)
    tracks = [str(r.track_id) for r in t.itertuples() if r.dance_type == "W" and str(r.track_id) in have]
    if not tracks:
        raise SystemExit(f"{ds.root}: no Waltz track with features (run `choreo features {ds.root}` first)")
    return max(tracks, key=lambda tid: len(load_grid(ds, tid)[1].times_s))


def model_side(ds, run_dir: str | None) -> dict[str, float]:
    """The strip's work at every step of every release dance, for the grammar (and the run)."""
    from choreo.annotator import suggestions
    from choreo.baselines.cau.data import Vocabulary, build_vocabulary, current_dances, tracks_with_features
    from choreo.baselines.cau.suggest import Suggester
    from choreo.baselines.cau.train import load_run
    from choreo.dataset.editing import StepSpec
    from choreo.dataset.music.pipeline import load_grid

    have = tracks_with_features(ds)
    dances = current_dances(ds, have, include=())
    out: dict[str, float] = {}
    kinds: list[tuple[str, Vocabulary, object]] = [("grammar", build_vocabulary(ds), None)]
    if run_dir:
        run = load_run(Path(run_dir))
        kinds.append((f"run {Path(run_dir).name}", run.vocab, run))
    for name, vocab, run in kinds:
        t0 = time.perf_counter()
        by_type = {}
        for d in dances:
            if d.dance_type not in by_type:
                same = [x for x in dances if x.dance_type == d.dance_type]
                by_type[d.dance_type] = (
                    Suggester.from_run(run, same) if run is not None else Suggester.from_dances(vocab, same)
                )
        out[f"{name}: build the suggesters of every type [ms]"] = 1000 * (time.perf_counter() - t0)
        times = []
        for d in dances:
            sg = by_type[d.dance_type]
            music = None
            if sg.reads_music and d.has_music:
                from choreo.baselines.cau.data import track_music

                music = track_music(ds, d.track_id)
            n_grid = len(load_grid(ds, d.track_id)[1].times_s) if d.has_music else None
            specs = [StepSpec(c, n) for c, n in zip(d.caus, d.n_beats)]
            offset = int(d.start_beat or 0)
            at = 0
            for i in range(len(specs) + 1):
                t1 = time.perf_counter()
                ctx, cursor = suggestions.context(d.dance_type, specs[:i], at, offset, None, n_grid, music)
                suggestions.strip(sg, ctx, offset, cursor, "")
                times.append(1000 * (time.perf_counter() - t1))
                if i < len(specs):
                    at += specs[i].n_beats
        out[f"{name}: strip per cursor, p50 [ms]"] = statistics.median(times)
        out[f"{name}: strip per cursor, p95 [ms]"] = percentile(times, 95)
        # the first cursor on a track encodes its music (once per track and run): the slowest call
        out[f"{name}: strip per cursor, max (a track's first, its music encoded) [ms]"] = max(times)
        print(f"{name}: {len(times)} cursor positions over {len(dances)} dances", flush=True)
    return out


def server_side(root: Path, track: str, cid: str, repeat: int) -> dict[str, float]:
    """A strip key's Streamlit run, and the Place button's, in-process (AppTest)."""
    from streamlit.testing.v1 import AppTest

    from choreo.annotator.views import strip as strip_view

    inner: list[float] = []
    real = strip_view.compute_strip

    def timed_strip(*a, **k):
        t0 = time.perf_counter()
        try:
            return real(*a, **k)
        finally:
            inner.append(1000 * (time.perf_counter() - t0))

    strip_view.compute_strip = timed_strip
    sys.argv = ["app.py", str(root)]
    at = AppTest.from_file(APP, default_timeout=120)
    at.run()
    at.switch_page("screens/annotate.py").run()
    at.sidebar.text_input(key="annotator").input("bench").run()
    at.selectbox(key="track").select(track).run()
    at.selectbox(key="dance").select(cid).run()
    if at.exception:
        raise SystemExit(f"the app failed: {[e.message for e in at.exception]}")
    keys, place = [], []
    for i in range(repeat):
        inner.clear()
        t0 = time.perf_counter()
        at.button(key=f"sugg_{i % 3}").click().run()
        keys.append(1000 * (time.perf_counter() - t0))
        share = sum(inner)
        t0 = time.perf_counter()
        at.button(key="btn_place").click().run()
        place.append(1000 * (time.perf_counter() - t0))
        if at.exception:
            raise SystemExit(f"the app failed: {[e.message for e in at.exception]}")
    strip_view.compute_strip = real
    return {
        "server: strip key to the new strip (whole page run), p50 [ms]": statistics.median(keys),
        "server: strip key to the new strip (whole page run), p95 [ms]": percentile(keys, 95),
        "server: Place button, the same page run, p50 [ms]": statistics.median(place),
        "server: the strip's own share of a run (last key) [ms]": share,
    }


def browser_side(root: Path, track: str, cid: str, n_steps: int, repeat: int) -> dict[str, float]:
    """Key 1 and key P to the figure showing the new step, in Chromium."""
    import shutil

    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    server, url = serve(APP, str(root))
    idle = '[data-testid="stApp"][data-test-script-state="notRunning"]'
    try:
        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=chromium, headless=True, args=["--no-sandbox", "--disable-gpu"])
            page = b.new_page(viewport={"width": 1500, "height": 1600})
            page.set_default_timeout(60_000)
            page.goto(f"{url}/annotate?annotator=bench&track={track}&dance={cid}")
            page.wait_for_function(BARS_JS, arg=n_steps)
            page.wait_for_selector(".st-key-sugg_0 button")
            page.wait_for_selector(idle)
            n, keys, place = n_steps, [], []
            for _ in range(repeat):
                for key, xs in (("1", keys), ("p", place)):
                    page.mouse.click(5, 5)  # focus on the page, not on a field
                    t0 = time.perf_counter()
                    page.keyboard.press(key)
                    page.wait_for_function(BARS_JS, arg=n + 1)
                    xs.append(1000 * (time.perf_counter() - t0))
                    n += 1
                    page.wait_for_selector(idle)
                    page.wait_for_selector(".st-key-sugg_0 button")
            b.close()
    finally:
        server.terminate()
        server.wait(10)
    print("browser key 1, every press [ms]: " + " ".join(f"{x:.0f}" for x in keys))
    return {
        "browser: key 1 to the figure, p50 [ms]": statistics.median(keys),
        "browser: key 1 to the figure, p95 [ms]": percentile(keys, 95),
        "browser: key P (Place) to the figure, p50 [ms]": statistics.median(place),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--release", default=os.environ.get("CHOREONET_RELEASE", str(REPO.parent / "shared" / "choreonet")))
    ap.add_argument("--dataset", help="an imported release with features (else imported here, features computed)")
    ap.add_argument("--run", help="a trained CAU run, timed beside the grammar")
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--no-browser", action="store_true")
    a = ap.parse_args()
    from choreo.dataset.annotation import new_dance
    from choreo.dataset.music.pipeline import load_grid, run_features
    from choreo.dataset.recipes.choreonet import import_release
    from choreo.dataset.store import Dataset

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "release"
        if a.dataset:
            import shutil

            shutil.copytree(a.dataset, root)
        else:
            import_release(Path(a.release), root)
        ds = Dataset.open(root)
        if not a.dataset:
            run_features(ds, None, workers=2)
        figures = model_side(ds, a.run)
        track = pick_track(ds)
        _, grid = load_grid(ds, track)
        c = new_dance(ds, track, "bench", grid.times_s, 4, [])
        figures.update(server_side(root, track, c.choreography_id, a.repeat))
        if not a.no_browser:
            c2 = new_dance(ds, track, "bench", grid.times_s, 4, [])
            figures.update(
                browser_side(root, track, c2.choreography_id, 1, a.repeat)
            )  # a new dance opens with one wait
    load = os.getloadavg()[0]
    print(json.dumps(figures))
    print(
        f"load average while measuring: {load:.1f} on {os.cpu_count()} CPUs"
        + ("  (not a quiet machine: figures are inflated)" if load > 1.0 else "")
    )
    for k, v in figures.items():
        verdict = ""
        if "to the new strip" in k or ("strip per cursor" in k and "max" not in k):
            verdict = "  ok" if v < 150 else "  OVER the target of 150"
        print(f"{k:72} {v:8.1f}{verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
