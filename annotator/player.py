"""The Edit view's playback: exact start, a playhead over the track figure, an optional click on the grid's beats,
keyboard shortcuts.

``st.audio`` serves the music but takes its start time as whole seconds (at
87 bpm that starts up to 1.4 beats early). A small script beside it (in a
same-origin component frame, so it can reach the page) seeks the page's audio
element to the exact start [s], draws a playhead line over the figure's plot
area while it plays (the view turns a page when the playhead leaves it), and,
when asked, plays a short click at every grid beat
(higher on downbeats) so the grid can be checked by ear.

The keyboard shortcuts press the page's own buttons (each keyed button carries
a ``st-key-<key>`` class), so a key does exactly what its button does.
"""

from __future__ import annotations

import json

PLAYER_JS = """
<div id="note" style="font:12px sans-serif;color:#555"></div>
<script>
const P = %(params)s;
const doc = window.parent.document;
const note = document.getElementById('note');
function audio() { return doc.querySelector('audio'); }
// The chart with the dance's beat marks (a steps chart), else the music chart above the steps lane (which draws
// its own playhead).
function plot() {
  const all = [...doc.querySelectorAll('.js-plotly-plot')].filter(g => g.isConnected && g._fullLayout);
  return all.find(g => g.data && g.data.some(d => d.name === 'dance beats'))
    || all.find(g => g.layout && g.layout.meta === 'choreo-music');
}
function xPixel(gd, t) {
  const tr = gd._fullData.find(d => d.name === 'dance beats');
  const xa = gd._fullLayout[tr ? tr.xaxis.replace('x', 'xaxis') : 'xaxis'];
  return xa._offset + xa.l2p(t);
}
function head(gd) {
  let h = gd.querySelector('#choreo-playhead');
  if (!h) {
    h = doc.createElement('div');
    h.id = 'choreo-playhead';
    h.style.cssText = 'position:absolute;top:0;bottom:0;width:2px;background:#2ca02c;'
      + 'pointer-events:none;z-index:10;display:none';
    gd.style.position = 'relative';
    gd.appendChild(h);
  }
  return h;
}
// Everything that outlives this frame (listeners, animation frames, the click's audio context) belongs to the
// page: Streamlit replaces this frame whenever its arguments change, and a removed frame's timers stop.
const W = window.parent;
let nextBeat = 0;
function click(down) {
  W.__choreoAudio = W.__choreoAudio || new (W.AudioContext || W.webkitAudioContext)();
  const ctx = W.__choreoAudio, o = ctx.createOscillator(), g = ctx.createGain();
  o.frequency.value = down ? 1760 : 880;
  g.gain.setValueAtTime(0.5, ctx.currentTime);
  g.gain.exponentialRampToValueAtTime(0.001, ctx.currentTime + 0.05);
  o.connect(g); g.connect(ctx.destination); o.start(); o.stop(ctx.currentTime + 0.06);
}
function seekBeat(t) { let i = 0; while (i < P.beats.length && P.beats[i] < t - 0.01) i++; return i; }
function frame() {
  const a = audio(), gd = plot();
  if (!a) return;
  const t = a.currentTime;
  if (!a.paused && W.__choreoShow) W.__choreoShow(t, 0.02);  // the view turns a page when the playhead leaves it
  if (gd) {
    const h = head(gd);
    h.style.left = xPixel(gd, t) + 'px';
    h.style.display = a.paused ? 'none' : 'block';
  }
  if (P.click && !a.paused) {
    while (nextBeat < P.beats.length && P.beats[nextBeat] <= t) {
      if (t - P.beats[nextBeat] < 0.08) click(P.down[nextBeat]);
      nextBeat++;
    }
  }
  W.__choreoTime = t;
  if (!a.paused) W.requestAnimationFrame(frame);
}
function bind() {
  const a = audio();
  if (!a) { setTimeout(bind, 100); return; }
  if (a.__choreoOff) a.__choreoOff();  // the listeners of the frame this one replaces
  const seek = () => {
    a.currentTime = P.start; nextBeat = seekBeat(P.start); note.textContent = 'plays from ' + P.start.toFixed(3) + ' s';
  };
  if (a.readyState >= 1) seek(); else a.addEventListener('loadedmetadata', seek, {once: true});
  const onPlay = () => W.requestAnimationFrame(frame);
  const onSeeked = () => { nextBeat = seekBeat(a.currentTime); frame(); };
  a.addEventListener('play', onPlay); a.addEventListener('seeked', onSeeked); a.addEventListener('pause', frame);
  a.__choreoOff = () => {
    a.removeEventListener('play', onPlay); a.removeEventListener('seeked', onSeeked);
    a.removeEventListener('pause', frame);
  };
  if (!a.paused) W.requestAnimationFrame(frame);
}
bind();
</script>
"""

KEYS_JS = """
<script>
// Installed once per tab: keys press the Edit view's buttons (ignored while typing in a field). The steps lane
// (annotator/assets/lane.js), where the view has one, takes its own keys before this map sees them.
if (!window.__choreoKeys) {
  window.__choreoKeys = true;
  // While a run redraws the page an old copy of a button can linger beside the new one: press the live one.
  const live = (sel) => [...document.querySelectorAll(sel)]
    .filter(b => !b.disabled && b.isConnected && b.offsetParent !== null).pop();
  const press = (key) => {
    const b = live('.st-key-' + key + ' button'); if (b) { b.click(); return true; } return false;
  };
  const step = (up) => {
    const b = live('.st-key-at_beat [data-testid="stNumberInputStep' + (up ? 'Up' : 'Down') + '"]');
    if (b) { b.click(); return true; } return false;
  };
  document.addEventListener('keydown', (ev) => {
    const t = ev.target;
    if (t && (t.tagName === 'INPUT' || t.tagName === 'TEXTAREA' || t.isContentEditable)) return;
    const k = ev.key, mod = ev.ctrlKey || ev.metaKey;
    let done = false;
    if (k === ' ') {
      const a = document.querySelector('audio'); if (a) { a.paused ? a.play() : a.pause(); done = true; }
    }
    else if (mod && (k === 'z' || k === 'Z')) done = press(ev.shiftKey ? 'btn_redo' : 'btn_undo');
    else if (mod && (k === 'y' || k === 'Y')) done = press('btn_redo');
    else if (mod) return;
    else if (k === 'ArrowRight') done = step(true);
    else if (k === 'ArrowLeft') done = step(false);
    else if (k === 'p' || k === 'Enter') done = press('btn_place');
    else if (k === 'n' || k === '0') done = press('btn_nil');
    else if (k === 'Delete' || k === 'Backspace') done = press('btn_delete');
    // The suggestion strip: 1-9 place the k-th suggestion, Shift+1-9 accept the continuation's first k steps (by the
    // key's code: with Shift, ev.key is the layout's symbol).
    else if (ev.shiftKey && /^(Digit|Numpad)[1-9]$/.test(ev.code)) done = press('cont_' + ev.code.slice(-1));
    else if (k >= '1' && k <= '9') done = press('sugg_' + (Number(k) - 1));
    if (done) ev.preventDefault();
  });
}
</script>
"""

SHORTCUTS = (
    ("Space", "play / pause"),
    ("← / →", "previous / next beat (the beat cursor)"),
    ("P or Enter", "place the chosen CAU at the beat cursor"),
    ("N or 0", "wait one beat at the beat cursor (insert NIL)"),
    ("Delete", "delete the selected steps"),
    ("Ctrl+Z / Ctrl+Shift+Z or Ctrl+Y", "undo / redo"),
    ("1 ... 9", "place the k-th suggestion at the beat cursor"),
    ("Shift+1 ... Shift+9", "accept the continuation's first k steps"),
)


def player_html(start_s: float, beat_times_s, downbeat, click: bool) -> str:
    """The script for the page's audio: seek to ``start_s`` [s] exactly, playhead, and beat clicks at ``beat_times_s``
    [s] if ``click``."""
    params = {
        "start": float(start_s),
        "beats": [round(float(t), 4) for t in beat_times_s],
        "down": [bool(d) for d in downbeat],
        "click": bool(click),
    }
    return PLAYER_JS % {"params": json.dumps(params)}
