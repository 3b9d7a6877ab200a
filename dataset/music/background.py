"""Feature extraction in the background of a long-running process (the annotator's server), its progress readable
from any thread.

An upload asks for the new track's features at once, and the page must stay usable
while they are computed, so :class:`FeatureQueue` runs
:func:`choreo.dataset.music.pipeline.run_features` in a thread of the server: one
request at a time per dataset (a second waits in the queue), in this process (the
networks are loaded once, :meth:`FeatureQueue.warm_up` loads them before the first
upload) with every core for the one track (:func:`choreo.dataset.music.networks.threads_for`).
Each request's progress is a :class:`FeatureProgress`: the track and step running, the
fraction done, and when it ends the run's summary or its error. Results are committed
by the pipeline as usual, so a page that reruns reads them like any other change.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from choreo.dataset.store import Dataset

# Share of a track's time each step takes (measured on the release, one process): the progress bar's weights.
STEP_SHARES = {
    "decode": 0.08,
    "resample": 0.01,
    "front_end": 0.15,
    "beat_rnn": 0.20,
    "onset_rnn": 0.16,
    "downbeat_rnn": 0.22,
    "chroma": 0.03,
    "tracking": 0.10,
    "commit": 0.05,
}
STEP_WORDS = {
    "decode": "decoding the audio",
    "resample": "resampling",
    "front_end": "spectrograms",
    "beat_rnn": "beat network",
    "onset_rnn": "onset network",
    "downbeat_rnn": "downbeat network",
    "chroma": "chroma",
    "tracking": "beat and bar tracking",
    "commit": "saving",
}


@dataclass(frozen=True)
class FeatureProgress:
    """Where one request stands."""

    request: int  # 1, 2, ... in the order asked
    track_ids: tuple[str, ...]
    state: str  # "queued", "running", "done" or "failed"
    tracks_done: int = 0
    track_id: str = ""  # the track being computed ('' when none)
    step: str = ""  # its step running now, a key of STEP_SHARES ('' when none)
    fraction: float = 0.0  # of the whole request, 0..1
    started_at_s: float = 0.0  # time.monotonic() when it started (0 while queued)
    elapsed_s: float = 0.0
    summary: str = ""  # the pipeline's report, once done
    error: str = ""  # why the request failed, or which tracks did
    failed_tracks: tuple[str, ...] = ()

    @property
    def finished(self) -> bool:
        return self.state in ("done", "failed")

    def words(self) -> str:
        """One line for a progress bar: "features of W-14: beat network (2 of 3 tracks done)"."""
        names = ", ".join(self.track_ids[:3]) + (
            f" and {len(self.track_ids) - 3} more" if len(self.track_ids) > 3 else ""
        )
        if self.state == "queued":
            return f"features of {names}: waiting for the run before"
        if self.finished:
            return f"features of {names}: {self.state} in {self.elapsed_s:.1f} s"
        what = STEP_WORDS.get(self.step, self.step or "starting")
        count = f" ({self.tracks_done} of {len(self.track_ids)} tracks done)" if len(self.track_ids) > 1 else ""
        return f"features of {self.track_id or names}: {what}{count}, {self.elapsed_s:.0f} s"


@dataclass
class _Request:
    progress: FeatureProgress
    actor: object = None
    steps_seen: list[str] = field(default_factory=list)  # of the track running


class FeatureQueue:
    """Feature requests for the dataset ``ds``, run one after another in a background thread.

    ``run`` is the pipeline's ``run_features`` (a test passes another with its signature).
    """

    def __init__(self, ds: Dataset, run: Callable | None = None):
        self.ds = ds
        self._run = run
        self._lock = threading.Lock()
        self._requests: list[_Request] = []
        self._thread: threading.Thread | None = None

    def submit(self, track_ids: list[str], actor: object = None) -> int:
        """Queue the features of ``track_ids``; returns at once with the request's number."""
        if not track_ids:
            raise ValueError("no tracks to extract features of")
        with self._lock:
            n = len(self._requests) + 1
            self._requests.append(_Request(FeatureProgress(n, tuple(track_ids), "queued"), actor))
            if self._thread is None or not self._thread.is_alive():
                name = f"features of {Path(self.ds.root).name}"
                self._thread = threading.Thread(target=self._work, name=name, daemon=True)
                self._thread.start()
        return n

    def progress(self, request: int) -> FeatureProgress:
        with self._lock:
            return self._live(self._requests[request - 1])

    def current(self) -> FeatureProgress | None:
        """The request running or waiting first, else the last one finished; None before any."""
        with self._lock:
            if not self._requests:
                return None
            waiting = [r for r in self._requests if not r.progress.finished]
            return self._live(waiting[0] if waiting else self._requests[-1])

    @property
    def busy(self) -> bool:
        with self._lock:
            return any(not r.progress.finished for r in self._requests)

    def wait(self, timeout_s: float | None = None) -> bool:
        """Until nothing is queued or running (True), or ``timeout_s`` passed (False)."""
        end = None if timeout_s is None else time.monotonic() + timeout_s
        while self.busy:
            if end is not None and time.monotonic() > end:
                return False
            time.sleep(0.05)
        return True

    @staticmethod
    def warm_up() -> threading.Thread:
        """Load the networks and run them once on a second of silence, in a background thread, so that the first
        request waits for neither (measured: the first track of a process otherwise takes 1-2 s longer, loading 25
        sessions, scipy's resampler and the trackers)."""

        def load() -> None:
            import numpy as np

            from choreo.dataset.music.extract import TrackingSettings, extract, track_beats

            act = extract(np.zeros((48000, 2), np.float32), 48000)  # 48 kHz stereo: the resampler's path too
            track_beats(act, TrackingSettings(60.0, 180.0, 4))

        t = threading.Thread(target=load, name="features warm-up", daemon=True)
        t.start()
        return t

    # -- the worker thread ------------------------------------------------------------------

    def _live(self, r: _Request) -> FeatureProgress:
        p = r.progress
        if p.state == "running":
            p = replace(p, elapsed_s=time.monotonic() - p.started_at_s)
        return p

    def _update(self, r: _Request, **changes) -> None:
        with self._lock:
            r.progress = replace(r.progress, **changes)

    def _work(self) -> None:
        while True:
            with self._lock:
                todo = next((r for r in self._requests if r.progress.state == "queued"), None)
                if todo is None:
                    self._thread = None
                    return
                todo.progress = replace(todo.progress, state="running", started_at_s=time.monotonic())
            self._serve(todo)

    def _serve(self, r: _Request) -> None:
        from choreo.dataset.music.pipeline import run_features

        run: Callable = self._run or run_features
        n = len(r.progress.track_ids)
        done: list[str] = []
        failed: list[str] = []

        def on_step(track_id: str, step: str) -> None:
            if track_id != r.progress.track_id:
                r.steps_seen = []
            r.steps_seen.append(step)
            within = sum(STEP_SHARES.get(s, 0.0) for s in r.steps_seen[:-1])
            self._update(r, track_id=track_id, step=step, fraction=(len(done) + min(within, 1.0)) / n)

        def on_result(res) -> None:
            done.append(res.track_id)
            if not res.ok:
                failed.append(res.track_id)
            self._update(r, tracks_done=len(done), fraction=len(done) / n, step="")

        t0 = r.progress.started_at_s
        try:
            summary = run(
                self.ds,
                list(r.progress.track_ids),
                workers=1,
                on_result=on_result,
                on_step=on_step,
                actor=r.actor,
            )
        except Exception as exc:  # the request fails, the server and the next request go on
            self._update(r, state="failed", error=f"{type(exc).__name__}: {exc}", elapsed_s=time.monotonic() - t0)
            return
        failures = tuple(failed)
        self._update(
            r,
            state="failed" if failures else "done",
            fraction=1.0,
            track_id="",
            step="",
            summary=summary.as_text(),
            error=f"{len(failures)} of {n} tracks failed: {', '.join(failures)}" if failures else "",
            failed_tracks=failures,
            elapsed_s=time.monotonic() - t0,
        )
