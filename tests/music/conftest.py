"""Fixtures of the music tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile as sf


@pytest.fixture
def write_audio(tmp_path):
    """Write samples as an audio file in a temporary directory."""

    def write(name: str, samples: np.ndarray, sr: int, subtype: str = "PCM_16") -> Path:
        p = tmp_path / name
        sf.write(p, samples, sr, subtype=subtype)
        return p

    return write
