"""Regenerate tests/data/golden_click_120bpm.npz (run when madmom or the extractor changes on purpose)."""

from pathlib import Path

import numpy as np

from choreo.dataset.demo import click_track
from choreo.dataset.music.extract import extract

if __name__ == "__main__":
    samples, _ = click_track()
    act = extract(samples, 22050)
    out = Path(__file__).with_name("golden_click_120bpm.npz")
    np.savez_compressed(out, beat=act.beat, onset=act.onset, downbeat=act.downbeat, chroma=act.chroma)
    print(out)
