"""Extraction on synthesised click tracks: beats within 20 ms, the pipeline's activations against madmom's, any rate
and channels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from choreo.dataset.demo import click_track
from choreo.dataset.music.extract import (
    TrackingSettings,
    extract,
    extract_naive,
    extract_reference,
    to_mono_44k,
    track_beats,
)

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden_click_120bpm.npz"
SETTINGS = TrackingSettings(90.0, 160.0, 4)


def beat_errors(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.array([np.min(np.abs(truth - t)) for t in found])


@pytest.fixture(scope="module")
def click():
    samples, truth = click_track()
    return samples, truth, extract(samples, 22050)


def test_beats_within_20ms(click):
    _, truth, act = click
    tr = track_beats(act, SETTINGS)
    assert abs(len(tr.beat_times_s) - len(truth)) <= 1
    assert beat_errors(tr.beat_times_s, truth).max() < 0.020
    # accented clicks are the downbeats: every 4th beat from the first
    downs = tr.beat_times_s[tr.beat_in_bar == 1]
    assert beat_errors(downs, truth[::4]).max() < 0.020


def test_golden_activations(click):
    """Activations of the click track against the stored golden file (tests/data/make_golden.py)."""
    _, _, act = click
    gold = np.load(GOLDEN)
    for name in ("beat", "onset", "downbeat", "chroma"):
        np.testing.assert_allclose(getattr(act, name), gold[name], atol=1e-4, err_msg=name)


@pytest.fixture(scope="module")
def naive(click):
    samples, _, _ = click
    return extract_naive(samples, 22050)


def test_reference_equals_madmom_processors(click, naive):
    """madmom's front end shared between the networks changes nothing: the same bytes as each processor alone."""
    samples, _, _ = click
    ref = extract_reference(samples, 22050)
    for name in ("beat", "onset", "downbeat", "chroma"):
        np.testing.assert_array_equal(getattr(ref, name), getattr(naive, name), err_msg=name)


def test_fast_pipeline_within_1e4_of_madmom_processors(click, naive):
    """The float32 front ends move the activations and the chroma by float32 rounding: well under 1e-4."""
    _, _, act = click
    for name in ("beat", "onset", "downbeat", "chroma"):
        got, want = getattr(act, name), getattr(naive, name)
        assert got.shape == want.shape, name
        np.testing.assert_allclose(got, want, atol=1e-4, rtol=0, err_msg=name)


def test_threads_do_not_change_activations(click):
    samples, _, act = click
    two = extract(samples, 22050, threads=2)
    for name in ("beat", "onset", "downbeat", "chroma"):
        np.testing.assert_array_equal(getattr(two, name), getattr(act, name), err_msg=name)
    with pytest.raises(ValueError, match="threads must be at least 1"):
        extract(samples, 22050, threads=0)


@pytest.mark.parametrize("sr, channels", [(8000, 1), (22050, 2), (44100, 1), (48000, 2), (96000, 1), (44100, 6)])
def test_any_rate_and_channels(sr, channels):
    samples, truth = click_track(duration_s=10.0, sr=sr)
    if channels > 1:
        samples = np.repeat(samples[:, None], channels, axis=1) * np.linspace(1.0, 0.5, channels)[None, :]
    tr = track_beats(extract(samples, sr), SETTINGS)
    assert beat_errors(tr.beat_times_s, truth).max() < 0.020


def test_resampling_keeps_duration():
    x = np.zeros((8000 * 3, 2), dtype=np.float32)
    assert len(to_mono_44k(x, 8000)) == 44100 * 3
    with pytest.raises(ValueError, match="samples must be"):
        to_mono_44k(np.zeros((2, 2, 2)), 44100)


@pytest.mark.parametrize(
    "lo, hi, bpb, match", [(100, 90, 4, "tempo range"), (0, 90, 4, "tempo range"), (60, 90, 1, "beats per bar")]
)
def test_bad_settings(lo, hi, bpb, match):
    with pytest.raises(ValueError, match=match):
        TrackingSettings(lo, hi, bpb)
