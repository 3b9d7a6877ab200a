"""The annotator's dance preview: the demo dance's steps as clips, assembled into one finite animation."""

from __future__ import annotations

import numpy as np
import pytest

from choreo.annotator.preview import dance_segments
from choreo.dataset.choreography import StepSpec
from choreo.dataset.demo import DEMO_TRACKS, beat_times_s
from choreo.dataset.mocap.assemble import assemble
from choreo.dataset.music.placement import dance_beat_times


def test_demo_dance_preview(demo):
    w = DEMO_TRACKS[0]
    specs = [StepSpec("NIL", 1), StepSpec("W-0-1", 6), StepSpec("W-1-1", 3)]
    bt = dance_beat_times(beat_times_s(w), 0, 10)
    segs, joints, bones = dance_segments(demo, specs, bt, demo.read_tables())
    a = assemble(segs)
    assert a.points.shape[1] == len(joints) and bones
    assert a.points.shape[0] == pytest.approx(10 * 60 / w.bpm * 25, abs=3)
    assert np.isfinite(a.points).all()
