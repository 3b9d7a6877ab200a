"""The Edit figure: long traces thinned without losing their peaks, and each rerun's figure holding the edit on a cached
static part."""

from __future__ import annotations

import base64
import json
import sys
import time
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
import pytest
from streamlit.testing.v1 import AppTest

from choreo.annotator.figures import thin_lines
from choreo.dataset.choreography import latest

APP = str(Path(__file__).resolve().parents[2] / "annotator" / "app.py")


def test_thin_lines_keeps_peaks_and_the_time_axis():
    rng = np.random.default_rng(0)
    t = np.arange(30_000) / 100.0  # 5 minutes at 100 fps
    y = rng.random(t.size) * 0.1
    y[[1234, 17_777, 29_999]] = [0.9, 1.0, 0.8]  # onsets the thinned line must still show
    chroma = rng.random((12, 3000))
    fig = go.Figure(
        [
            go.Scatter(x=t, y=y, mode="lines", name="env"),
            go.Scatter(x=[0.0, 1.0, None, 2.0, 3.0], y=[0, 1, None, 0, 1], mode="lines", name="beat lines"),
            go.Heatmap(x=np.arange(3000) / 10.0, z=chroma, name="chroma"),
        ]
    )
    thin_lines(fig, max_points=3000, max_columns=1500)
    env, lines, heat = fig.data
    assert env.x is None and len(env.y) <= 3000 and env.y.dtype == np.float32
    k = int(np.ceil(t.size / 3000))
    for i, v in ((1234, 0.9), (17_777, 1.0), (29_999, 0.8)):
        assert env.y[i // k] == pytest.approx(v)  # each peak in its bucket, at its time
        assert abs(env.x0 + (i // k) * env.dx - t[i]) <= k / 100.0
    assert list(lines.x) == [0.0, 1.0, None, 2.0, 3.0]  # a line with breaks is left as it is
    assert heat.x is None and np.asarray(heat.z).shape == (12, 1500) and np.asarray(heat.z).dtype == np.uint8
    assert heat.x0 + 1499 * heat.dx == pytest.approx(299.85, abs=0.2)


def _points(v) -> int:
    if isinstance(v, dict) and "bdata" in v:  # plotly sends numpy arrays as typed binary
        return len(base64.b64decode(v["bdata"])) // np.dtype(v["dtype"]).itemsize
    return len(v) if isinstance(v, list) else 0


def _chart(at: AppTest, trace: str):
    for el in at.get("plotly_chart"):
        spec = json.loads(el.proto.spec)
        if any(d.get("name") == trace for d in spec["data"]):
            return el.proto.id, spec
    raise AssertionError(f"no chart with the trace {trace!r} on the page")


def _lane(at: AppTest) -> dict:
    """The data the Edit view gave its steps lane (annotator/lane.py) in the last run."""
    (el,) = [e for e in at.get("bidi_component") if e.proto.component_name == "choreo.steps_lane"]
    return json.loads(el.proto.json)


@pytest.mark.slow
def test_each_rerun_sends_the_edit_to_the_lane_and_leaves_the_music_chart(demo, monkeypatch):
    from choreo.dataset.music.pipeline import load_grid, run_features

    run_features(demo, ["demo-waltz"], workers=1)
    monkeypatch.setattr(sys, "argv", ["app.py", str(demo.root)])
    at = AppTest.from_file(APP, default_timeout=60)
    at.run()
    at.switch_page("screens/annotate.py").run()
    at.sidebar.text_input(key="annotator").input("Bea").run()
    at.selectbox(key="track").select("demo-waltz").run()
    at.selectbox(key="dance").select("+ new dance").run()
    at.button(key="create_dance").click().run()
    before = _lane(at)
    music_id, music = _chart(at, "RMS")
    at.selectbox(key="palette_cau").select("W-1-1").run()
    assert _lane(at)["cau"] == "W-1-1" and _lane(at)["n"] == 3  # the palette's choice, in the run that made it
    at.button(key="btn_place").click().run()
    assert not at.exception, [e.message for e in at.exception]
    after = _lane(at)
    assert before["steps"] == [["NIL", 1]] and after["steps"] == [["NIL", 1], ["W-1-1", 3]]
    assert after["cursor"] == 4  # the beat cursor moved on to the end of the step
    assert after["hist"]["states"][after["hist"]["cursor"]] == after["steps"] and after["hist"]["cursor"] >= 1
    grid = load_grid(demo, "demo-waltz")[1]
    offset = int(latest(demo.read("choreographies")).set_index("choreography_id").loc[after["cid"], "grid_offset_beat"])
    assert after["beats"][:5] == pytest.approx([float(t) for t in grid.times_s[offset : offset + 5]], abs=1e-4)
    assert after["beats"] == before["beats"] and after["down"] == before["down"]
    # The music is a chart of its own that the edit leaves as it was: the same element id, so the browser keeps it
    # as drawn, and only the lane's data goes again.
    assert _chart(at, "RMS") == (music_id, music)
    assert {"RMS", "beat activation", "chroma"} <= {d["name"] for d in music["data"]}
    assert not [d for d in music["data"] if d["name"] in ("CAU steps", "dance beats")]
    # no axis sizes its margin to its labels (Streamlit's theme would: plotly then draws the chart twice, and the
    # lane, which takes the music chart's plot area, would follow it late)
    assert (music["layout"]["margin"]["l"], music["layout"]["margin"]["r"]) == (50, 20)
    axes = [v for k, v in music["layout"].items() if k.startswith(("xaxis", "yaxis"))]
    assert len(axes) >= 4 and all(a["automargin"] is False for a in axes)
    assert max(_points(d.get(k)) for d in music["data"] for k in ("x", "y")) <= 3000


def _titles(spec: dict) -> list[str]:
    return [a["text"] for a in spec["layout"].get("annotations", [])]


@pytest.mark.slow
def test_a_track_without_features_shows_no_empty_rows_and_says_how_to_get_them(demo, monkeypatch):
    """The demo ships beat grids but no madmom features: its figure has the waveform and the beat marks, no blank
    chroma band, a shorter music chart, and a line saying how to get them; after Extract features on the Tracks
    page, the full figure on the grid that was corrected."""
    from choreo.dataset.music.pipeline import load_grid, tracks_without_features

    monkeypatch.setattr(sys, "argv", ["app.py", str(demo.root)])
    assert tracks_without_features(demo) == ["demo-chacha", "demo-waltz"]

    def open_waltz() -> AppTest:
        at = AppTest.from_file(APP, default_timeout=60)
        at.run()
        at.switch_page("screens/annotate.py").run()
        at.sidebar.text_input(key="annotator").input("Bea").run()
        at.selectbox(key="track").select("demo-waltz").run()
        assert not at.exception, [e.message for e in at.exception]
        return at

    at = open_waltz()
    music = _chart(at, "RMS")[1]
    assert _titles(music) == ["Waveform", "Beats"]
    assert {d["name"] for d in music["data"]} == {"RMS", "beats", "downbeats"}
    notes = [c.value for c in at.caption if "No music features for demo-waltz" in c.value]
    assert len(notes) == 1 and f"choreo features {demo.root} --tracks demo-waltz" in notes[0]
    short = music["layout"]["height"]

    at = AppTest.from_file(APP, default_timeout=120)
    at.run()
    at.switch_page("screens/tracks.py").run()
    line = next(c.value for c in at.caption if "no music features yet" in c.value)
    assert "demo-chacha, demo-waltz" in line and "no beat grid" not in line  # the demo's grids are exact
    at.button(key="extract_missing").click().run()
    assert not at.exception, [e.message for e in at.exception]
    # The features are computed in the server's background while the page goes on: wait for them, as a person
    # watching the progress bar would, then look at the page again.
    deadline = time.monotonic() + 240
    while tracks_without_features(demo) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert tracks_without_features(demo) == []
    at.run()
    assert not at.exception, [e.message for e in at.exception]
    assert not any("no music features yet" in c.value for c in at.caption)
    assert load_grid(demo, "demo-waltz")[0] == "corrected"  # the features leave the corrected grid as it was
    at = open_waltz()
    music = _chart(at, "RMS")[1]
    assert _titles(music) == ["Waveform", "Activations", "Chroma"]
    assert {"beat activation", "onset activation", "chroma"} <= {d["name"] for d in music["data"]}
    assert not [c.value for c in at.caption if "No music features" in c.value]
    assert music["layout"]["height"] > short + 150  # the chroma and activation rows take room only when drawn
    assert _lane(at)["steps"]  # the dance's steps in the lane under it


def test_the_player_gets_the_wav_as_vorbis_of_the_same_length(demo):
    import io

    import soundfile as sf

    from choreo.annotator.state import player_audio

    tr = demo.read("tracks").set_index("track_id").loc["demo-waltz"]
    assert str(tr["path"]).endswith(".wav")
    wav = demo.resolve(str(tr["path"]))
    data, mime = player_audio.__wrapped__(str(demo.root), str(tr["path"]), str(tr["sha256"]))
    assert mime == "audio/ogg" and data[:4] == b"OggS"
    assert len(data) < wav.stat().st_size / 4  # the page fetches a fraction of the WAV
    with sf.SoundFile(io.BytesIO(data)) as got, sf.SoundFile(str(wav)) as want:
        assert got.samplerate == want.samplerate
        assert (
            abs(got.frames - want.frames) <= want.samplerate // 100
        )  # the same music, to 10 ms: the player seeks on it
