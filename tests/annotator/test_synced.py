"""The preview player: one HTML component where the music's clock drives the motion."""

import json
import re

import numpy as np
import pytest

from choreo.annotator.synced import synced_player_html
from choreo.dataset.mocap.plot import animation_figure


def test_player_names_frames_and_embeds_the_audio():
    pts = np.random.default_rng(0).normal(size=(50, 3, 3))
    fig = animation_figure(pts, ["a", "b", "c"], 25.0, max_frames=10)
    html = synced_player_html(fig, b"RIFFxxxxWAVE", "audio/wav", 1.5, 25.0)
    assert 'id="music"' in html and "data:audio/wav;base64," in html
    assert re.search(r"const fps = 25\.0+, start = 1\.50+, names = \[0, 5, 10", html)
    spec = json.loads(re.search(r"const fig = (.*);\nconst fps", html).group(1))
    assert (
        "sliders" not in spec["layout"] and "updatemenus" not in spec["layout"]
    )  # the audio player is the only transport
    assert len(spec["frames"]) == 10
    assert "<script src=" not in html  # plotly.js is inlined: nothing is downloaded at run time


def test_player_needs_frames():
    import plotly.graph_objects as go

    with pytest.raises(ValueError, match="no animation frames"):
        synced_player_html(go.Figure(), b"", "audio/wav", 0.0, 25.0)
