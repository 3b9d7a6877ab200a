"""One player for music and motion: the audio's clock drives the animation's frames.

A plotly animation and an ``st.audio`` player run on two clocks that drift apart
and start separately. Here both live in one HTML component: the figure's frames
are named by their index into the assembled motion, and while the audio plays a
requestAnimationFrame loop shows the frame for ``(currentTime - start_s) * fps``.
Seeking or pausing the audio moves or stops the dance with it.
"""

from __future__ import annotations

import base64
import json

PLAYER_JS = """
const fig = %(fig)s;
const fps = %(fps)f, start = %(start)f, names = %(names)s;
const div = document.getElementById('motion');
const audio = document.getElementById('music');
Plotly.newPlot(div, fig.data, fig.layout).then(() => Plotly.addFrames(div, fig.frames));
let shown = -1;
function show(t) {
  const k = Math.round((t - start) * fps);
  // the frame shown is the last named frame at or before k (frames are subsampled)
  let i = 0;
  while (i + 1 < names.length && names[i + 1] <= k) i++;
  if (k < 0) i = 0;
  if (i !== shown) {
    shown = i;
    Plotly.animate(div, [String(names[i])],
                   {mode: 'immediate', frame: {duration: 0, redraw: true}, transition: {duration: 0}});
    document.getElementById('clock').textContent = (t - start).toFixed(2) + ' s into the dance';
  }
}
function loop() { show(audio.currentTime); if (!audio.paused) requestAnimationFrame(loop); }
audio.addEventListener('play', () => requestAnimationFrame(loop));
audio.addEventListener('seeked', () => show(audio.currentTime));
audio.addEventListener('loadedmetadata', () => { audio.currentTime = start; show(start); });
"""


def synced_player_html(fig, audio_bytes: bytes, mime: str, start_s: float, fps: float, height_px: int = 560) -> str:
    """HTML with the figure (frames named by motion frame index) and the audio, kept in step.

    ``start_s``: where in the music the motion's frame 0 is (the dance's first beat) [s];
    ``fps``: frame rate of the motion the frame names count [fps].
    """
    spec = json.loads(fig.to_json())
    names = sorted(int(f["name"]) for f in spec.get("frames", []))
    if not names:
        raise ValueError("the figure has no animation frames to play")
    spec["layout"].pop("updatemenus", None)  # the audio player is the only play button
    spec["layout"].pop("sliders", None)
    spec["layout"]["height"] = height_px
    src = f"data:{mime};base64,{base64.b64encode(audio_bytes).decode('ascii')}"
    js = PLAYER_JS % {"fig": json.dumps(spec), "fps": fps, "start": start_s, "names": json.dumps(names)}
    return (
        f"<script>{_plotly_js()}</script>"
        f'<audio id="music" controls preload="auto" src="{src}" style="width:100%"></audio>'
        f'<div id="clock" style="font:12px sans-serif;color:#555">press play: the dance starts with the music</div>'
        f'<div id="motion" style="height:{height_px}px"></div>'
        f"<script>{js}</script>"
    )


def _plotly_js() -> str:
    """plotly.js from the installed plotly package (no download at run time)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()
