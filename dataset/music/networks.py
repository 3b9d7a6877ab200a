"""madmom's network ensembles run on onnxruntime sessions of their own, members in parallel where cores allow.

Each of the beat, onset and downbeat models is an ensemble of 8 bidirectional
RNNs whose predictions are averaged (madmom's ``average_predictions``: summed in
member order, divided by 8); deep chroma is one feed-forward network. The members are the ONNX files madmom ships; each
runs in an onnxruntime session of one thread from zero state, exactly as
madmom's ``NeuralNetworkEnsemble`` runs it, so the activations are madmom's to the
bit (a test compares them). What differs is how they are scheduled:

* ``threads`` members run at once on a thread pool (onnxruntime releases the
  GIL), so a single track uses every core it is given. A member's result does not
  depend on the thread that ran it, and the average is taken in member order, so
  the activations do not depend on ``threads`` either.
* A member's session is stateless here (the zero state is passed on each call),
  so two tracks may be computed at once in one process without sharing state.

Why not one session per ensemble: the members differ in their weights, so ONNX
has no batch to put them in. Rewriting each member's forward/backward pairs of
layers into bidirectional ops (which needs the ``onnx`` package) gives the same
activations to the bit, but measured on 4 minutes of input, one thread, it was
1.0x (beats), 1.15x (onsets) and 1.0x (downbeats) as fast: the recurrence itself
(onnxruntime's LSTM, about 1 us a step at 25 units), not the calls around it, is
the time. Two members in one op with block-diagonal weights was 1.35x (beats) and
2.1x (onsets), but sums in another order (activations moved by 1e-7), so the
cache would depend on whether ``onnx`` is installed; left out.

:func:`threads_for` chooses the threads of a process from the cores it may use
and the processes that share them, so two workers on two cores never ask for
four threads.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, which a container's limit narrows), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def threads_for(workers: int, cores: int | None = None) -> int:
    """Threads for each of ``workers`` processes sharing ``cores`` (default: this machine's): the cores divided
    between them, at least 1. One upload on two cores: 2; two workers on two cores: 1 each."""
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    return max(1, (cores or available_cores()) // workers)


def _session_options(ort):
    so = ort.SessionOptions()
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.intra_op_num_threads = 1  # the members' LSTMs are too small to split; parallelism is across members
    so.inter_op_num_threads = 1
    # Each session would otherwise keep an arena sized for the longest track it has seen: measured on a
    # 243 s track, peak RSS 2.2 GB with arenas, 1.1 GB without, and no slower.
    so.enable_cpu_mem_arena = False
    so.enable_mem_pattern = False
    return so


@dataclass(frozen=True)
class _Member:
    session: Any  # onnxruntime.InferenceSession (onnxruntime ships no types)
    input_name: str
    output_name: str
    zero_state: dict[str, np.ndarray]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        (out,) = self.session.run([self.output_name], {self.input_name: x, **self.zero_state})
        out = np.asarray(out)
        return out.squeeze() if out.ndim > 1 else out  # as madmom returns it


class Ensemble:
    """One of madmom's network ensembles: ``ensemble(x)`` is the members' average prediction for ``x``,
    (n_frames, n_features) float32 -> (n_frames,) or (n_frames, n_classes)."""

    def __init__(self, model_files: list[str]):
        import onnxruntime as ort

        from choreo.dataset.music.extract import quiet_onnxruntime

        quiet_onnxruntime()
        self.members: list[_Member] = []
        for f in model_files:
            s = ort.InferenceSession(f, sess_options=_session_options(ort), providers=["CPUExecutionProvider"])
            inputs = s.get_inputs()
            zero = {i.name: np.zeros(tuple(int(d) for d in i.shape), np.float32) for i in inputs[1:]}
            # the first output is the prediction; the others are the final states madmom keeps for streaming
            self.members.append(_Member(s, inputs[0].name, s.get_outputs()[0].name, zero))

    def __call__(self, x: np.ndarray, pool: ThreadPoolExecutor | None = None) -> np.ndarray:
        from madmom.ml.nn import average_predictions

        x = np.ascontiguousarray(x, dtype=np.float32)
        preds = list(pool.map(lambda m: m(x), self.members)) if pool else [m(x) for m in self.members]
        return average_predictions(preds)  # madmom's own order of summation


@dataclass(frozen=True)
class Ensembles:
    beat: Ensemble
    onset: Ensemble
    downbeat: Ensemble
    chroma: Ensemble  # deep chroma: one feed-forward network


@cache
def ensembles() -> Ensembles:
    """The beat, onset, downbeat and chroma networks, loaded once per process (25 sessions, about a second)."""
    from madmom.models import BEATS_BLSTM, CHROMA_DNN, DOWNBEATS_BLSTM, ONSETS_BRNN

    return Ensembles(
        Ensemble(list(BEATS_BLSTM)),
        Ensemble(list(ONSETS_BRNN)),
        Ensemble(list(DOWNBEATS_BLSTM)),
        Ensemble(list(CHROMA_DNN)),
    )
