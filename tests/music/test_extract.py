"""Extraction on synthesised click tracks: beats within 20 ms, shared front end == naive, any rate and channels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from choreo.dataset.demo import click_track
from choreo.dataset.music.extract import TrackingSettings, extract, extract_naive, to_mono_44k, track_beats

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


def test_shared_front_end_equals_madmom_processors(click):
    samples, _, act = click
    naive = extract_naive(samples, 22050)
    for name in ("beat", "onset", "downbeat", "chroma"):
        np.testing.assert_array_equal(getattr(act, name), getattr(naive, name), err_msg=name)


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
