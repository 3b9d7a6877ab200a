"""The spectrogram front end of madmom's beat, onset and downbeat networks, one STFT pass per frame size.

The three RNNs [1-3] read the same kind of input: the signal at 44.1 kHz framed at
100 fps (hop 441 samples) with frame sizes 1024, 2048 and 4096 and a Hann window,
the STFT magnitude (without the Nyquist bin) filtered by logarithmic filterbanks
(fmin 30 Hz, fmax 17 kHz, filters normalised to area 1), ``log10(mul * x + 1)``,
and beside it the positive difference to the frame ``diff_frames`` earlier:

=========  ==============================  ===  ==========  =========
network    bands per octave (1024/2048/4096)  mul  diff ratio  features
=========  ==============================  ===  ==========  =========
beats      6 / 6 / 6                       1    0.5         266
onsets     6 / 6 / 6                       5    0.25        266
downbeats  3 / 6 / 12                      1    0.5         314
=========  ==============================  ===  ==========  =========

madmom computes each frame's FFT on its own in a Python loop (scipy.fftpack,
float64, complex output) and every processor repeats the framing and the STFT.
Here each frame size is transformed once, in blocks of frames, with a real FFT in
float32 (scipy's pocketfft), and only the bins some filter covers are kept. The
filterbanks are madmom's own. The inputs differ from madmom's by float32 rounding:
at most 2e-5 on a synthesised full-scale signal (the tests' bound), 6e-6 measured
on the release's music. Most activations move by less than 1e-4, but the beat
network amplifies differences of this size at some frames (on 2 of the release's
47 tracks by up to 0.04, moving a beat by one frame; a 1e-7 perturbation of
madmom's own inputs does the same), so the detected grids are compared, not the
bytes (``benchmarks/compare_grids.py``).

The result does not depend on ``workers`` (threads): they split the work by frame
size and pocketfft's by frame, and each frame's transform is the same on any
thread; the filterbank products run on one BLAS thread (see
:func:`choreo.dataset.music.extract.extract`).

[1] S. Böck, M. Schedl, "Enhanced Beat Tracking with Context-Aware Neural Networks", DAFx 2011.
[2] S. Böck, A. Arzt, F. Krebs, M. Schedl, "Online Real-time Onset Detection with Recurrent Neural Networks",
    DAFx 2012.
[3] S. Böck, F. Krebs, G. Widmer, "Joint Beat and Downbeat Tracking with Recurrent Neural Networks", ISMIR 2016.
[4] F. Korzeniowski, G. Widmer, "Feature Learning for Chord Recognition: The Deep Chroma Extractor", ISMIR 2016.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

SAMPLE_RATE_HZ = 44100
HOP_SAMPLES = 441  # 100 fps at 44.1 kHz, exactly
FRAME_SIZES = (1024, 2048, 4096)
FMIN_HZ, FMAX_HZ = 30.0, 17000.0
BEAT_BANDS = {1024: 6, 2048: 6, 4096: 6}  # bands per octave
DOWNBEAT_BANDS = {1024: 3, 2048: 6, 4096: 12}
BLOCK_FRAMES = 128  # frames transformed at once: 2 MB at 4096 samples, in cache from the window to the filterbank


@dataclass(frozen=True)
class NetworkInputs:
    """What each network reads, at 100 fps."""

    beat: np.ndarray  # (n_frames, 266) float32: per frame size, 6-band log spectrum (mul 1), its positive difference
    onset: np.ndarray  # (n_frames, 266) float32: the same with mul 5 and diff ratio 0.25
    downbeat: np.ndarray  # (n_frames, 314) float32: 3/6/12 bands per octave for 1024/2048/4096, mul 1

    @property
    def n_frames(self) -> int:
        return int(self.beat.shape[0])


def diff_frames(diff_ratio: float, frame_size: int, hop_samples: int = HOP_SAMPLES) -> int:
    """Frames back to the one a difference is taken to: where the Hann window falls to ``diff_ratio`` of its
    maximum, in hops (madmom's rule; at 441 samples per hop 1/1/2 for ratio 0.5 and 1/2/3 for 0.25)."""
    window = np.hanning(frame_size)
    sample = int(np.argmax(window > float(diff_ratio) * window.max()))
    return int(max(1, round((frame_size / 2 - sample) / hop_samples)))


@dataclass(frozen=True)
class _Bank:
    """The filterbanks of one frame size side by side, restricted to the bins they cover."""

    lo_bin: int
    hi_bin: int  # half-open
    matrix: np.ndarray  # (hi_bin - lo_bin, sum of bands) float32
    columns: dict[int, slice]  # bands per octave -> columns of ``matrix``


def _make_bank(frame_size: int, banks: list[tuple[int, float, float, bool]]) -> _Bank:
    """madmom's logarithmic filterbanks (bands per octave, fmin, fmax, unique filters) side by side."""
    from madmom.audio.filters import LogarithmicFilterbank
    from madmom.audio.stft import fft_frequencies

    freqs = fft_frequencies(frame_size // 2, SAMPLE_RATE_HZ)
    parts, columns, at = [], {}, 0
    for bands, fmin, fmax, unique in banks:
        fb = np.asarray(
            LogarithmicFilterbank(
                freqs, num_bands=bands, fmin=fmin, fmax=fmax, norm_filters=True, unique_filters=unique
            ),
            dtype=np.float32,
        )
        parts.append(fb)
        columns[bands] = slice(at, at + fb.shape[1])
        at += fb.shape[1]
    full = np.hstack(parts)
    used = np.flatnonzero(full.any(axis=1))
    lo, hi = int(used[0]), int(used[-1]) + 1
    return _Bank(lo, hi, np.ascontiguousarray(full[lo:hi]), columns)


@cache
def _bank(frame_size: int) -> _Bank:
    bands = sorted({BEAT_BANDS[frame_size], DOWNBEAT_BANDS[frame_size]})
    return _make_bank(frame_size, [(b, FMIN_HZ, FMAX_HZ, True) for b in bands])


def n_frames_of(n_samples: int, hop_samples: int = HOP_SAMPLES) -> int:
    """Frames of a signal of ``n_samples`` (as long as a frame's centre is in the signal)."""
    return int(np.ceil(n_samples / hop_samples))


def filtered_spectrogram(x: np.ndarray, frame_size: int, workers: int = 1) -> dict[int, np.ndarray]:
    """Bands per octave -> (n_frames, n_bands) float32 filtered STFT magnitude of the signal ``x`` (44.1 kHz mono)
    at 100 fps, the filterbanks of the beat, onset and downbeat networks."""
    return _filtered(x, frame_size, HOP_SAMPLES, _bank(frame_size), workers)


def _filtered(x: np.ndarray, frame_size: int, hop: int, bank: _Bank, workers: int) -> dict[int, np.ndarray]:
    """Frame ``i`` is centred on sample ``hop * i``; the parts of a frame outside the signal are zeros."""
    from scipy.fft import rfft

    half = frame_size // 2
    n = n_frames_of(len(x), hop)
    padded = np.zeros(half + len(x) + frame_size, dtype=np.float32)
    padded[half : half + len(x)] = x
    frames = np.lib.stride_tricks.sliding_window_view(padded, frame_size)[::hop][:n]  # (n, frame_size), a view
    window = np.hanning(frame_size).astype(np.float32)
    out = np.empty((n, bank.matrix.shape[1]), dtype=np.float32)
    block = np.empty((BLOCK_FRAMES, frame_size), dtype=np.float32)
    for start in range(0, n, BLOCK_FRAMES):
        stop = min(start + BLOCK_FRAMES, n)
        b = block[: stop - start]
        np.multiply(frames[start:stop], window, out=b)
        # overwrite_x: the block is scratch, and pocketfft is a third faster when it may work in place
        spec = rfft(b, axis=1, workers=workers, overwrite_x=True)[:, bank.lo_bin : bank.hi_bin]  # complex64
        np.dot(np.abs(spec), bank.matrix, out=out[start:stop])
    return {bands: out[:, cols] for bands, cols in bank.columns.items()}


# Deep chroma [4] reads 15 frames (the frame and 7 on each side) of a 24-band log spectrogram of 8192-sample frames
# at 10 fps, 65 Hz to 2.1 kHz, filters that fall on the same bins merged.
CHROMA_FRAME_SIZE, CHROMA_HOP_SAMPLES, CHROMA_CONTEXT = 8192, 4410, 7
CHROMA_BANDS, CHROMA_FMIN_HZ, CHROMA_FMAX_HZ = 24, 65.0, 2100.0


@cache
def _chroma_bank() -> _Bank:
    return _make_bank(CHROMA_FRAME_SIZE, [(CHROMA_BANDS, CHROMA_FMIN_HZ, CHROMA_FMAX_HZ, True)])


def chroma_input(x: np.ndarray, workers: int = 1) -> np.ndarray:
    """(n_frames, 15 * 105) float32 input of the deep chroma network at 10 fps from ``x`` (44.1 kHz mono): each
    frame's log spectrum with its 7 neighbours on each side (zeros beyond the signal), flattened."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    spec = _filtered(x, CHROMA_FRAME_SIZE, CHROMA_HOP_SAMPLES, _chroma_bank(), workers)[CHROMA_BANDS]
    spec = np.log10(spec + np.float32(1))
    c = CHROMA_CONTEXT
    padded = np.zeros((len(spec) + 2 * c, spec.shape[1]), dtype=np.float32)
    padded[c : c + len(spec)] = spec
    windows = np.lib.stride_tricks.sliding_window_view(padded, (2 * c + 1, spec.shape[1]))[:, 0]  # (n, 15, bands)
    return np.ascontiguousarray(windows.reshape(len(spec), -1))


def _log_and_diff(filtered: np.ndarray, mul: float, diff_ratio: float, frame_size: int) -> np.ndarray:
    """(n_frames, 2 * n_bands): ``log10(mul * x + 1)`` beside its positive difference (zeros for the first frames)."""
    spec = filtered * np.float32(mul) if mul != 1 else filtered.copy()
    spec += np.float32(1)
    np.log10(spec, out=spec)
    k = diff_frames(diff_ratio, frame_size)
    diff = np.zeros_like(spec)
    np.subtract(spec[k:], spec[:-k], out=diff[k:])
    np.maximum(diff, 0, out=diff)
    return np.hstack([spec, diff])


def network_inputs(x: np.ndarray, workers: int = 1) -> NetworkInputs:
    """The inputs of the beat, onset and downbeat networks from ``x``, (n,) float32 mono at 44.1 kHz.

    With ``workers`` > 1 the frame sizes are computed at once on that many threads (numpy, pocketfft and the
    BLAS release the GIL): the window, magnitude and filterbank steps are then parallel too, not only the FFTs.
    """
    x = np.ascontiguousarray(x, dtype=np.float32)
    if workers > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(workers) as pool:
            parts = list(pool.map(lambda fs: _frame_size_inputs(x, fs), sorted(FRAME_SIZES, reverse=True)))[::-1]
    else:
        parts = [_frame_size_inputs(x, fs) for fs in FRAME_SIZES]
    beat, onset, down = zip(*parts)
    return NetworkInputs(np.hstack(beat), np.hstack(onset), np.hstack(down))


def _frame_size_inputs(x: np.ndarray, fs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One frame size's part of the beat, onset and downbeat inputs."""
    bands = filtered_spectrogram(x, fs, workers=1)
    six = bands[BEAT_BANDS[fs]]
    beat = _log_and_diff(six, 1, 0.5, fs)
    onset = _log_and_diff(six, 5, 0.25, fs)
    same = DOWNBEAT_BANDS[fs] == BEAT_BANDS[fs]
    return beat, onset, beat if same else _log_and_diff(bands[DOWNBEAT_BANDS[fs]], 1, 0.5, fs)


def network_inputs_madmom(x: np.ndarray) -> NetworkInputs:
    """The same inputs through madmom's own processors, one STFT per frame size shared between them (the reference
    :func:`network_inputs` is compared with; equal to what madmom's RNN processors compute themselves)."""
    from madmom.audio.signal import FramedSignal, Signal
    from madmom.audio.spectrogram import (
        FilteredSpectrogram,
        LogarithmicSpectrogram,
        Spectrogram,
        SpectrogramDifferenceProcessor,
    )
    from madmom.audio.stft import ShortTimeFourierTransform

    sig = Signal(np.asarray(x, dtype=np.float32), sample_rate=SAMPLE_RATE_HZ, num_channels=1)
    beat, onset, down = [], [], []
    for fs in FRAME_SIZES:
        # The processor (not the bare class) stacks the spectrogram beside its difference, as the
        # networks expect. New ones per frame size: a processor caches diff_frames from its first input.
        diff_beat = SpectrogramDifferenceProcessor(diff_ratio=0.5, positive_diffs=True, stack_diffs=np.hstack)
        diff_onset = SpectrogramDifferenceProcessor(diff_ratio=0.25, positive_diffs=True, stack_diffs=np.hstack)
        diff_down = SpectrogramDifferenceProcessor(diff_ratio=0.5, positive_diffs=True, stack_diffs=np.hstack)
        stft = ShortTimeFourierTransform(FramedSignal(sig, frame_size=fs, fps=100))
        spec = Spectrogram(stft)
        six = FilteredSpectrogram(spec, num_bands=6, fmin=FMIN_HZ, fmax=FMAX_HZ, norm_filters=True)
        log1 = LogarithmicSpectrogram(six, mul=1, add=1)
        log5 = LogarithmicSpectrogram(six, mul=5, add=1)
        if DOWNBEAT_BANDS[fs] == 6:
            dlog = log1
        else:
            dlog = LogarithmicSpectrogram(
                FilteredSpectrogram(spec, num_bands=DOWNBEAT_BANDS[fs], fmin=FMIN_HZ, fmax=FMAX_HZ, norm_filters=True),
                mul=1,
                add=1,
            )
        # np.array(...) keeps only the numbers: madmom's spectrogram objects hold references back to
        # their STFT, which would keep every frame size's complex STFT (the largest arrays) alive.
        beat.append(np.array(diff_beat(log1)))
        onset.append(np.array(diff_onset(log5)))
        down.append(np.array(diff_down(dlog)))
        del stft, spec, six, log1, log5, dlog
    return NetworkInputs(np.hstack(beat), np.hstack(onset), np.hstack(down))
