"""Features in the background: a request returns at once, reports its steps and fraction, queues behind another, and
fails without stopping the queue; on the demo, a real request ends with the track's grid."""

from __future__ import annotations

import threading
import time

import pytest

from choreo.dataset.music.background import STEP_SHARES, FeatureQueue
from choreo.dataset.store import DatasetError


class Stand:
    """What the queue keeps of a dataset: its root (the stand-in run reads nothing)."""

    def __init__(self, root):
        self.root = root


class Summary:
    def __init__(self, text: str):
        self.text = text

    def as_text(self) -> str:
        return self.text


class Result:
    def __init__(self, track_id: str, ok: bool = True):
        self.track_id, self.ok = track_id, ok


class GatedRun:
    """A stand-in for run_features: reports two steps per track, then waits for the test to let each track end."""

    def __init__(self):
        self.gates: dict[str, threading.Event] = {}
        self.reached: dict[str, threading.Event] = {}
        self.calls: list[list[str]] = []

    def gate(self, track_id: str) -> threading.Event:
        self.reached.setdefault(track_id, threading.Event())
        return self.gates.setdefault(track_id, threading.Event())

    def __call__(self, ds, track_ids, workers, on_result, on_step, actor):
        assert workers == 1  # in the server's process, where the networks are loaded once
        self.calls.append(list(track_ids))
        for t in track_ids:
            if t == "bad":
                raise DatasetError("no track 'bad'")
            on_step(t, "decode")
            on_step(t, "front_end")
            on_step(t, "beat_rnn")
            self.reached.setdefault(t, threading.Event()).set()
            if not self.gate(t).wait(10):
                raise TimeoutError(t)
            on_result(Result(t, ok=t != "broken"))
        return Summary(f"{len(track_ids)} tracks computed")


def test_a_request_returns_at_once_and_reports_its_steps(tmp_path):
    run = GatedRun()
    q = FeatureQueue(Stand(tmp_path), run=run)
    t0 = time.monotonic()
    n = q.submit(["W-1", "W-2"])
    assert time.monotonic() - t0 < 0.5 and n == 1
    assert run.gate("W-1") is not None and run.reached["W-1"].wait(5)
    p = q.progress(n)
    assert (p.state, p.track_id, p.step, p.tracks_done) == ("running", "W-1", "beat_rnn", 0) and q.busy
    # decode and the front end are behind it, of 2 tracks: (0.08 + 0.15) / 2
    assert p.fraction == pytest.approx((STEP_SHARES["decode"] + STEP_SHARES["front_end"]) / 2)
    assert p.words() == f"features of W-1: beat network (0 of 2 tracks done), {p.elapsed_s:.0f} s"
    run.gate("W-1").set()
    assert run.reached.setdefault("W-2", threading.Event()).wait(5)
    p = q.progress(n)
    assert p.tracks_done == 1 and 0.5 < p.fraction < 1.0
    run.gate("W-2").set()
    assert q.wait(5)
    p = q.progress(n)
    assert (p.state, p.fraction, p.summary, p.error) == ("done", 1.0, "2 tracks computed", "") and not q.busy


def test_a_second_request_waits_for_the_first(tmp_path):
    run = GatedRun()
    q = FeatureQueue(Stand(tmp_path), run=run)
    first = q.submit(["W-1"])
    assert run.gate("W-1") is not None and run.reached["W-1"].wait(5)
    second = q.submit(["C-1"])
    assert q.progress(second).state == "queued"
    assert q.progress(second).words() == "features of C-1: waiting for the run before"
    assert q.current().request == first
    run.gate("W-1").set()
    run.gate("C-1").set()
    assert q.wait(5)
    assert run.calls == [["W-1"], ["C-1"]] and q.progress(second).state == "done"
    assert q.current().request == second  # the last finished, once nothing waits


def test_a_failing_request_is_reported_and_the_next_one_runs(tmp_path):
    run = GatedRun()
    run.gate("W-3").set()
    run.gate("broken").set()
    q = FeatureQueue(Stand(tmp_path), run=run)
    bad = q.submit(["bad"])
    partly = q.submit(["broken", "W-3"])
    assert q.wait(5)
    p = q.progress(bad)
    assert p.state == "failed" and p.error == "DatasetError: no track 'bad'"
    p = q.progress(partly)
    assert (p.state, p.failed_tracks, p.error) == ("failed", ("broken",), "1 of 2 tracks failed: broken")


def test_an_empty_request_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no tracks"):
        FeatureQueue(Stand(tmp_path)).submit([])


@pytest.mark.slow
def test_the_demo_waltz_in_the_background_ends_with_its_grid(demo):
    from choreo.dataset.music.pipeline import load_activations, load_grid

    q = FeatureQueue(demo)
    FeatureQueue.warm_up().join()
    n = q.submit(["demo-waltz"])
    seen = []
    while not q.progress(n).finished:
        seen.append(q.progress(n))
        time.sleep(0.01)
    p = q.progress(n)
    assert p.state == "done", p.error
    fractions = [s.fraction for s in seen]
    assert fractions == sorted(fractions) and {"front_end", "beat_rnn", "tracking"} <= {s.step for s in seen}
    assert load_activations(demo, "demo-waltz").beat.size == pytest.approx(4000, abs=2)
    assert len(load_grid(demo, "demo-waltz", "detected")[1]) > 50
