"""What ``choreo synthesize`` writes, built in memory: BVH with continuous angles, the release JSON, the HTML player.

BVH angles. Each rotation has many Euler triples: adding 360 degrees to an
angle, and for any Tait-Bryan order (three different axes, e.g. ZXY) the pair
``(a, b, c)`` and ``(a + 180, 180 - b, c + 180)``. A per-frame conversion picks
the principal triple, which wraps at +-180 and flips near b = +-90: an
importer that interpolates channels (Blender does) then spins the joint the
long way round. :func:`continuous_euler` picks, frame by frame, the triple
nearest the previous frame's, so consecutive frames never differ by more than
180 degrees in any channel while the rotation each frame encodes is unchanged.

That is not enough near b = +-90 (gimbal lock), where the first and third
angles swing by up to 180 degrees for a small turn of the joint: with ZXY for
every joint a synthesized Tango had LWrist's X at 67 then 229 degrees from one
frame to the next, and 1,724 middle angles within 5 degrees of +-90. So each
joint gets its own order (:func:`choose_euler_order`): of the six Tait-Bryan
orders, the one whose middle angle stays furthest from +-90 over the dance's
frames, so the lock lies outside the poses the joint takes. BVH lists the
channels in that order and applies them in it (``Zrotation Xrotation
Yrotation`` is R = Rz Rx Ry, scipy's intrinsic ``'ZXY'``); every reader that
follows the CHANNELS line (Blender, bvhio, MotionBuilder) reads it so.

The player page is one HTML file: the music as a base64 ``data:`` URI in an
``<audio>`` element (play, pause, seek), the joint centres as JSON, and a
canvas that draws the stick skeleton of the frame at the audio's
``currentTime``. It fetches nothing from the network.
"""

from __future__ import annotations

import base64
import html
import json
import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from choreo.baselines.motion.sequence import DanceMotion
from choreo.dataset.mocap import bvh
from choreo.dataset.mocap.io import BvhData
from choreo.dataset.timebase import s_to_music_frame


def continuous_euler(euler_deg: np.ndarray) -> np.ndarray:
    """Tait-Bryan Euler angles ``(n, k, 3)`` [deg] (any order of three different axes) made continuous frame to
    frame (see the module docstring)."""
    e = np.asarray(euler_deg, dtype=np.float64)
    if e.ndim != 3 or e.shape[2] != 3:
        raise ValueError(f"Euler angles must be (n_frames, n_joints, 3), got {e.shape}")
    out = e.copy()
    alt = np.stack([e[..., 0] + 180.0, 180.0 - e[..., 1], e[..., 2] + 180.0], axis=-1)  # the same rotation
    for k in range(1, e.shape[0]):
        prev = out[k - 1]
        best, best_cost = None, None
        for cand in (e[k], alt[k]):
            c = cand + 360.0 * np.round((prev - cand) / 360.0)  # nearest 360-degree copy of each angle
            cost = np.abs(c - prev).max(axis=-1)
            if best is None:
                best, best_cost = c, cost
            else:
                take = cost < best_cost
                best = np.where(take[:, None], c, best)
                best_cost = np.minimum(cost, best_cost)
        out[k] = best
    return out


EULER_ORDERS = ("ZXY", "ZYX", "XYZ", "XZY", "YXZ", "YZX")  # the six Tait-Bryan orders, scipy intrinsic


def choose_euler_order(quat: np.ndarray, orders: tuple[str, ...] = EULER_ORDERS) -> str:
    """The Tait-Bryan order of ``orders`` whose middle angle keeps furthest from +-90 degrees over the rotations
    ``quat`` (n, 4): the largest ``|middle|`` over the frames is smallest (the first order on ties)."""
    r = Rotation.from_quat(np.asarray(quat, dtype=np.float64))
    worst = {}
    for o in orders:
        with warnings.catch_warnings():  # at the lock scipy warns and still returns a valid triple
            warnings.simplefilter("ignore", UserWarning)
            worst[o] = float(np.abs(r.as_euler(o, degrees=True)[:, 1]).max())
    return min(orders, key=lambda o: (worst[o], orders.index(o)))


def euler_report(b: BvhData, near_deg: float = 5.0) -> dict:
    """How a BVH's rotation channels move: the largest one-frame change of any rotation channel [deg], the largest
    one-frame turn of any joint that it encodes [deg], the most any channel moved beyond its joint's turn in one
    frame where that turn is under 20 degrees [deg] (a flip: the angles swing where the joint hardly turns), and
    how many middle angles lie within
    ``near_deg`` of +-90 (where the order locks)."""
    col, jumps, turns, excess, near = 0, [0.0], [0.0], [0.0], 0
    for ch in b.channels:
        rot = [k for k, c in enumerate(ch) if c.endswith("rotation")]
        if len(rot) == 3:
            e = b.motion[:, col + rot[0] : col + rot[0] + 3]
            order = "".join(ch[k][0] for k in rot)
            if len(e) > 1:
                jumps.append(float(np.abs(np.diff(e, axis=0)).max()))
                r = Rotation.from_euler(order, e, degrees=True)
                turn = np.degrees((r[:-1].inv() * r[1:]).magnitude())
                turns.append(float(turn.max()))
                small = turn < 20.0  # a flip: a small turn, a large swing (large turns move any triple a lot)
                if small.any():
                    excess.append(float((np.abs(np.diff(e, axis=0)).max(axis=1) - turn)[small].max()))
            near += int((np.abs(np.abs(e[:, 1]) - 90.0) < near_deg).sum())
        col += len(ch)
    return {
        "max_channel_jump_deg": max(jumps),
        "max_joint_turn_deg": max(turns),
        "max_excess_deg": max(excess),
        "near_lock": near,
    }


def dance_bvh(d: DanceMotion, unit_per_mm: float = 0.1) -> BvhData:
    """The dance as BVH data (y up, centimetres by default): each joint's rotation channels in its own order
    (:func:`choose_euler_order`), continuous frame to frame (:func:`continuous_euler`)."""
    b = bvh.to_bvh(d.skeleton_motion(), unit_per_mm)
    C = Rotation.from_matrix(bvh.LAB_TO_BVH)
    channels, columns = [], []
    col = 0
    for j, ch in enumerate(b.channels):
        if not ch:
            channels.append(ch)
            continue
        pos = [c for c in ch if c.endswith("position")]
        if pos:
            columns.append(b.motion[:, col : col + len(pos)])
        q = (C * Rotation.from_quat(d.local_quat[:, j]) * C.inv()).as_quat()  # the rotation in BVH axes
        order = choose_euler_order(q)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            e = Rotation.from_quat(q).as_euler(order, degrees=True)
        columns.append(continuous_euler(e[:, None, :])[:, 0])
        channels.append((*pos, *(f"{a}rotation" for a in order)))
        col += len(ch)
    motion = np.concatenate(columns, axis=1) if columns else b.motion
    return BvhData(b.names, b.parents, b.offsets, tuple(channels), b.frame_time_s, motion)


def release_dance(
    name: str, dance_type: str, steps: list[tuple[str, int]], start_s: float, end_s: float, dance_id: int = 1
) -> dict:
    """One dance in the release's ``choreography/<type>.json`` form (music frames at 25 fps)."""
    return {
        "name": name,
        "dance_type": dance_type,
        "dance_id": dance_id,
        "start_pos": s_to_music_frame(start_s),
        "end_pos": s_to_music_frame(end_s),
        "movements": [c for c, _ in steps],
        "durations": [int(n) for _, n in steps],
    }


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;margin:1em;background:#fafafa}}
canvas{{background:#fff;border:1px solid #ccc;cursor:grab}}
#info{{font-family:monospace}}</style></head>
<body><h3>{title}</h3>
<audio id="audio" controls preload="auto" src="{audio}"></audio>
<div id="info"></div>
<canvas id="view" width="720" height="540"></canvas>
<p>Drag to turn the view. The skeleton shows the frame at the music's current time.</p>
<script id="motion" type="application/json">{data}</script>
<script>
"use strict";
const M = JSON.parse(document.getElementById("motion").textContent);
const audio = document.getElementById("audio"), cv = document.getElementById("view"), ctx = cv.getContext("2d");
const info = document.getElementById("info");
let yaw = -0.6, pitch = 0.25, drag = null;
cv.addEventListener("mousedown", e => {{ drag = [e.clientX, e.clientY, yaw, pitch]; }});
window.addEventListener("mouseup", () => {{ drag = null; }});
window.addEventListener("mousemove", e => {{ if (drag) {{ yaw = drag[2] + (e.clientX - drag[0]) * 0.01;
  pitch = Math.max(-1.4, Math.min(1.4, drag[3] + (e.clientY - drag[1]) * 0.01)); }} }});
function frameAt(t) {{ return Math.max(0, Math.min(M.n_frames - 1, Math.floor((t - M.start_s) * M.fps))); }}
function project(p, c) {{
  const x = p[0] - c[0], y = p[1] - c[1], z = p[2];
  const xr = x * Math.cos(yaw) - y * Math.sin(yaw), yr = x * Math.sin(yaw) + y * Math.cos(yaw);
  const depth = yr * Math.cos(pitch) + z * Math.sin(pitch), up = z * Math.cos(pitch) - yr * Math.sin(pitch);
  const s = 0.22 * 4000 / (4000 + depth);
  return [cv.width / 2 + xr * s, cv.height * 0.85 - up * s];
}}
function draw() {{
  const k = frameAt(audio.currentTime), P = M.frames[k], c = M.frames[k][0];
  ctx.clearRect(0, 0, cv.width, cv.height);
  ctx.strokeStyle = "#ddd"; ctx.beginPath();
  for (let g = -2000; g <= 2000; g += 500) {{
    let a = project([c[0] + g, c[1] - 2000, 0], c), b = project([c[0] + g, c[1] + 2000, 0], c);
    ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
    a = project([c[0] - 2000, c[1] + g, 0], c); b = project([c[0] + 2000, c[1] + g, 0], c);
    ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
  }}
  ctx.stroke();
  ctx.strokeStyle = "#1f4e9c"; ctx.lineWidth = 4; ctx.beginPath();
  for (const [p, j] of M.bones) {{
    const a = project(P[p], c), b = project(P[j], c); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
  }}
  ctx.stroke();
  const s = M.step_of_frame[k];
  info.textContent = `t ${{audio.currentTime.toFixed(2)}} s  frame ${{k}}/${{M.n_frames}}  `
    + `step ${{s + 1}}: ${{M.steps[s]}}`;
  window.__frame = k;
  requestAnimationFrame(draw);
}}
requestAnimationFrame(draw);
</script></body></html>
"""


def player_html(
    title: str, audio: bytes, audio_mime: str, d: DanceMotion, step_names: list[str], max_fps: float = 30.0
) -> str:
    """The self-contained player page (see the module docstring); frames thinned to at most ``max_fps``."""
    every = max(1, int(np.ceil(d.fps / max_fps - 1e-9)))
    centres = d.joint_centres_mm()[::every]
    data = {
        "fps": d.fps / every,
        "start_s": d.start_s,
        "n_frames": int(centres.shape[0]),
        "joints": list(d.joints),
        "bones": [[p, j] for j, p in enumerate(d.parents) if p >= 0],
        "steps": step_names,
        "step_of_frame": d.step_of_frame[::every].astype(int).tolist(),
        "frames": np.round(np.nan_to_num(centres), 1).tolist(),
    }
    text = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")  # no '</script>' inside the script element
    uri = f"data:{audio_mime};base64,{base64.b64encode(audio).decode('ascii')}"
    return _PAGE.format(title=html.escape(title), audio=uri, data=text)
