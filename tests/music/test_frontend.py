"""The float32 front end against madmom's processors: the networks' inputs, frame counts, differences, threads."""

from __future__ import annotations

import numpy as np
import pytest

from choreo.dataset.demo import click_track
from choreo.dataset.music.extract import to_mono_44k
from choreo.dataset.music.frontend import (
    BLOCK_FRAMES,
    chroma_input,
    diff_frames,
    n_frames_of,
    network_inputs,
    network_inputs_madmom,
)

# madmom's inputs are log10(x + 1) of magnitudes summed in float64; float32 rounding of a full-scale
# signal's spectrum moves them by a few 1e-6 (measured 6e-6 on a minute of the release's music).
TOLERANCE = 2e-5


def music_like(duration_s: float = 12.0, seed: int = 0) -> np.ndarray:
    """Clicks at 120 bpm over a chord, a chirp and noise at up to full scale, at 44.1 kHz: every band gets energy."""
    rng = np.random.default_rng(seed)
    clicks, _ = click_track(duration_s=duration_s, sr=44100)
    t = np.arange(len(clicks)) / 44100
    chord = sum(0.2 * np.sin(2 * np.pi * f * t) for f in (110.0, 138.6, 164.8))
    chirp = 0.2 * np.sin(2 * np.pi * (50 * t + 600 * t**2))
    x = clicks + chord + chirp + 0.05 * rng.standard_normal(len(t))
    return (x / np.abs(x).max()).astype(np.float32)


@pytest.fixture(scope="module")
def both():
    x = music_like()
    return x, network_inputs(x), network_inputs_madmom(x)


def test_inputs_equal_madmom_within_tolerance(both):
    _, fast, ref = both
    for name, n_features in (("beat", 266), ("onset", 266), ("downbeat", 314)):
        got, want = getattr(fast, name), getattr(ref, name)
        assert got.dtype == np.float32 and got.shape == want.shape == (1200, n_features), name
        np.testing.assert_allclose(got, want, atol=TOLERANCE, rtol=0, err_msg=name)
    # the comparison is not vacuous: the inputs carry energy in every column somewhere
    assert (ref.beat.max(axis=0) > 0).all() and (ref.downbeat.max(axis=0) > 0).all()


def test_inputs_of_resampled_stereo_equal_madmom():
    clicks, _ = click_track(duration_s=6.0, sr=22050)
    x = to_mono_44k(np.stack([clicks, 0.5 * clicks], axis=1), 22050)
    fast, ref = network_inputs(x), network_inputs_madmom(x)
    np.testing.assert_allclose(fast.onset, ref.onset, atol=TOLERANCE, rtol=0)


@pytest.mark.parametrize("n_samples", [1, 440, 441, 442, 4096, 441 * BLOCK_FRAMES, 441 * BLOCK_FRAMES + 1])
def test_frame_count_and_edges_as_madmom(n_samples):
    """Frames are centred on samples 0, 441, ...; the signal's ends and a block boundary change nothing."""
    x = music_like(1.0)[:n_samples] if n_samples <= 44100 else np.resize(music_like(2.0), n_samples)
    fast, ref = network_inputs(x), network_inputs_madmom(x)
    assert fast.n_frames == ref.n_frames == n_frames_of(n_samples) == -(-n_samples // 441)
    np.testing.assert_allclose(fast.downbeat, ref.downbeat, atol=TOLERANCE, rtol=0)


@pytest.mark.parametrize(
    "ratio, frame_size, frames",
    [(0.5, 1024, 1), (0.5, 2048, 1), (0.5, 4096, 2), (0.25, 1024, 1), (0.25, 2048, 2), (0.25, 4096, 3)],
)
def test_diff_frames(ratio, frame_size, frames):
    """By hand: the Hann window falls to half its height 1/4 of the frame from its centre (1024 samples of 4096:
    2.3 hops, so 2) and to a quarter 1/3 of the way (1365 of 4096: 3.1 hops)."""
    assert diff_frames(ratio, frame_size) == frames


def test_differences_are_positive_and_start_at_zero(both):
    _, fast, _ = both
    diffs = fast.onset[:, 39:78]  # the 1024 frame size's 39 bands, then their differences (1 frame back)
    assert (diffs >= 0).all() and not diffs[0].any() and diffs[1:].any()
    # the 4096 frame size's onset differences reach 3 frames back: the first 3 are zeros
    late = fast.onset[:, 266 - 49 :]
    assert not late[:3].any() and late[3:].any()


def test_fft_threads_give_the_same_bytes(both):
    x, fast, _ = both
    two = network_inputs(x, workers=2)
    for name in ("beat", "onset", "downbeat"):
        np.testing.assert_array_equal(getattr(two, name), getattr(fast, name), err_msg=name)


def madmom_chroma_input(x: np.ndarray) -> np.ndarray:
    """What madmom's deep chroma processor hands its network: its chain up to the network."""
    from madmom.audio.chroma import DeepChromaProcessor
    from madmom.audio.signal import Signal

    chain = DeepChromaProcessor().processors[:-1]  # the last processor is the network
    data = Signal(x, sample_rate=44100, num_channels=1)
    for p in chain:
        data = p(data)
    return np.asarray(data)


@pytest.mark.parametrize("n_samples", [44100 * 12, 4410 * 3 + 1, 100])
def test_chroma_input_equals_madmom(n_samples):
    """15 frames of 105 bands at 10 fps, zeros beyond the signal's ends, as madmom's chain builds them."""
    x = np.resize(music_like(), n_samples)
    got, want = chroma_input(x), madmom_chroma_input(x)
    assert got.shape == want.shape == (-(-n_samples // 4410), 15 * 105)
    np.testing.assert_allclose(got, want, atol=TOLERANCE, rtol=0)
    assert want.any()
