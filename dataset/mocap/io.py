"""Mocap file I/O: C3D read and write (ezc3d), BVH write and parse, HTML pictures.

This is the only mocap module that touches files; the solver, gap filling and
beat detection take the in-memory arrays this module returns.

C3D conventions handled on reading (:func:`read_c3d`):

* labels with a subject prefix (``vskvsk2:LFHD``) are split into subject and label;
* point units ``mm``, ``cm`` or ``m`` are normalised to millimetres;
* a missing sample may be stored as NaN, as a negative residual (the C3D
  standard's "invalid" flag, which ezc3d turns into NaN) or as exactly (0, 0, 0)
  (Vicon and Motion Analysis exports); all three become NaN;
* integer and float storage (``POINT:SCALE`` > 0 or < 0) are decoded by ezc3d;
* a file shorter than its header promises (truncated) is refused, because ezc3d
  silently returns only the frames it could read.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dataset.store import DatasetError, atomic_output, atomic_write_bytes

UNIT_TO_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0}


class MocapError(DatasetError):
    """A motion-capture file or request the toolkit cannot use (exit code 2); names the file."""


@dataclass(frozen=True)
class MarkerData:
    """Marker trajectories of one C3D file, in millimetres, gaps as NaN."""

    source: str  # file name, for messages
    labels: tuple[str, ...]  # without subject prefix, e.g. 'LFHD'
    raw_labels: tuple[str, ...]  # as stored, e.g. 'vskvsk2:LFHD'
    subject: str | None  # the common subject prefix, or None
    positions_mm: np.ndarray = field(repr=False)  # (n_frames, n_markers, 3) [mm], NaN = missing
    frame_rate_hz: float = 0.0  # [Hz]
    first_frame: int = 0  # header's first frame number (informative; frames count from 0)
    units: str = "mm"  # units as stored in the file

    @property
    def n_frames(self) -> int:
        return int(self.positions_mm.shape[0])

    @property
    def n_markers(self) -> int:
        return int(self.positions_mm.shape[1])

    def index(self) -> dict[str, int]:
        """Label -> marker column."""
        return {m: i for i, m in enumerate(self.labels)}


def split_label(raw: str) -> tuple[str | None, str]:
    """('vskvsk2', 'LFHD') from 'vskvsk2:LFHD'; (None, 'LFHD') without a prefix."""
    raw = raw.strip()
    if ":" in raw:
        subject, label = raw.rsplit(":", 1)
        if label:
            return subject or None, label
    return None, raw


def _header_promise(path: Path) -> tuple[int, float] | None:
    """(bytes the header's frame range needs, frames it promises), or None when it cannot say.

    Reads the 512-byte C3D header directly (words: 1 parameter block, 2 points,
    3 analog samples per frame, 4/5 first/last frame, 7-8 scale, 9 data start).
    """
    with open(path, "rb") as fh:
        head = fh.read(512)
        if len(head) < 512:
            return None
        fh.seek((head[0] - 1) * 512)
        pblock = fh.read(4)
    if len(pblock) < 4:
        return None
    proc = pblock[3]  # 84 Intel, 85 DEC (little-endian words), 86 MIPS (big-endian)
    endian = ">" if proc == 86 else "<"
    n_points, n_analog, first, last = struct.unpack(endian + "4H", head[2:10])
    data_start = struct.unpack(endian + "H", head[16:18])[0]
    # Only the sign of the scale matters (negative = float storage). Its sign bit is
    # bit 15 of the second word (Intel), the first word (DEC) or the first byte's top bit (MIPS).
    w1, w2 = struct.unpack(endian + "2H", head[12:16])
    negative = bool((w2 if proc == 84 else w1) & 0x8000)
    if last == 0xFFFF or data_start < 2:
        return None  # frame counts above 65535 live in parameters; ezc3d reads those
    n_frames = max(0, last - first + 1)
    bytes_per = 4 if negative else 2
    need = (data_start - 1) * 512 + n_frames * (n_points * 4 + n_analog) * bytes_per
    return need, n_frames


def read_c3d(path: Path | str) -> MarkerData:
    """Read the point data of a C3D file, or raise :class:`MocapError` naming the file."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise MocapError(f"{path}: no such file")
    with open(path, "rb") as fh:
        head = fh.read(2)
    # Byte 2 of every C3D file is 0x50; checking it first turns a non-C3D file into
    # a clear message instead of an ezc3d parser error.
    if len(head) < 2 or head[1] != 0x50:
        raise MocapError(f"{path}: not a C3D file (byte 2 is not 0x50)")
    promise = _header_promise(path)
    size = path.stat().st_size
    if promise is not None and promise[1] == 0:
        raise MocapError(f"{path}: holds no frames (its header's frame range is empty)")
    if promise is not None and size < promise[0]:
        raise MocapError(f"{path}: truncated: the header promises {promise[1]} frames ({promise[0]} bytes) but the file has {size} bytes")
    try:
        c = ezc3d.c3d(str(path), extract_forceplat_data=False)
    except Exception as exc:  # ezc3d raises plain RuntimeError/ValueError for broken files
        raise MocapError(f"{path}: not a readable C3D file ({exc})") from None
    params = c["parameters"]["POINT"]
    rate = float(params["RATE"]["value"][0]) if "RATE" in params and len(params["RATE"]["value"]) else float(c["header"]["points"]["frame_rate"])
    if not (math.isfinite(rate) and rate > 0):
        raise MocapError(f"{path}: point frame rate is {rate:g} Hz; a C3D file needs a positive POINT:RATE")
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, n_markers, n_frames)
    if pts.ndim != 3 or pts.shape[1] == 0:
        raise MocapError(f"{path}: holds no markers (POINT:USED is 0)")
    if pts.shape[2] == 0:
        raise MocapError(f"{path}: holds no frames")
    units_raw = params.get("UNITS", {}).get("value", ["mm"])
    units = (str(units_raw[0]).strip() if len(units_raw) else "mm") or "mm"
    if units.lower() not in UNIT_TO_MM:
        raise MocapError(f"{path}: point units {units!r} are not one of {sorted(UNIT_TO_MM)}")
    xyz = np.ascontiguousarray(pts[:3].transpose(2, 1, 0)) * UNIT_TO_MM[units.lower()]  # (n_frames, n_markers, 3) [mm]
    res = c["data"]["meta_points"]["residuals"]
    missing = ~np.isfinite(xyz).all(axis=2) | np.all(xyz == 0.0, axis=2)
    if res is not None and np.size(res):
        missing |= np.asarray(res)[0].T < 0
    xyz[missing] = np.nan
    if missing.all():
        raise MocapError(f"{path}: every marker is missing in every one of its {xyz.shape[0]} frames")
    raw = tuple(str(s) for s in params.get("LABELS", {}).get("value", []))
    raw = raw + tuple(f"point{i}" for i in range(len(raw), xyz.shape[1]))
    raw = raw[: xyz.shape[1]]
    split = [split_label(r) for r in raw]
    labels = tuple(lab for _, lab in split)
    if len(set(labels)) < len(labels):
        labels = raw  # several subjects share labels: keep them apart by their prefixes
    subjects = {s for s, _ in split if s}
    subject = subjects.pop() if len(subjects) == 1 else None
    first = int(c["header"]["points"]["first_frame"])
    return MarkerData(path.name, labels, raw, subject, xyz, rate, max(first, 0), units)


def write_c3d(path: Path | str, labels: list[str] | tuple[str, ...], positions_mm: np.ndarray, frame_rate_hz: float) -> None:
    """Write points ``(n_frames, n_points, 3)`` [mm] as a float C3D file; NaN -> residual -1 (invalid).

    Missing samples are written the portable way, coordinates 0 and residual -1,
    which every C3D reader understands; the file is written atomically.
    """
    import ezc3d

    pos = np.asarray(positions_mm, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[1] != len(labels):
        raise ValueError(f"points must have shape (n_frames, {len(labels)}, 3), got {pos.shape}")
    if not frame_rate_hz > 0:
        raise ValueError(f"frame rate must be positive, got {frame_rate_hz} Hz")
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(frame_rate_hz)]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    missing = ~np.isfinite(pos).all(axis=2)  # (n_frames, n_points)
    data = np.ones((4, pos.shape[1], pos.shape[0]))
    data[:3] = np.where(missing[:, :, None], 0.0, pos).transpose(2, 1, 0)
    c["data"]["points"] = data
    c["data"]["meta_points"]["residuals"] = np.where(missing.T, -1.0, 0.0)[None]
    with atomic_output(Path(path), suffix=".tmp.c3d") as tmp:
        c.write(str(tmp))


# -- BVH -------------------------------------------------------------------------------


@dataclass(frozen=True)
class BvhData:
    """A BVH file's content: hierarchy (joints in file order) and motion channels.

    ``channels[j]`` are joint ``j``'s channel names in file order (empty for an end
    site); ``motion`` has one column per channel in the same order.
    """

    names: tuple[str, ...]  # joint names; end sites are named '<parent>_end'
    parents: tuple[int, ...]  # index of the parent, -1 for the root
    offsets: np.ndarray  # (n_joints, 3) offset from the parent joint [file units]
    channels: tuple[tuple[str, ...], ...]
    frame_time_s: float  # [s]
    motion: np.ndarray  # (n_frames, n_channels)

    @property
    def is_end_site(self) -> tuple[bool, ...]:
        return tuple(len(c) == 0 for c in self.channels)


def bvh_text(b: BvhData) -> str:
    """The BVH text of ``b`` (HIERARCHY then MOTION), joints nested in file order."""
    children: dict[int, list[int]] = {i: [] for i in range(len(b.names))}
    for i, p in enumerate(b.parents):
        if p >= 0:
            children[p].append(i)
    lines: list[str] = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        ox, oy, oz = (float(v) for v in b.offsets[j])
        if not b.channels[j]:
            lines.extend([f"{ind}End Site", f"{ind}{{", f"{ind}\tOFFSET {ox:.6f} {oy:.6f} {oz:.6f}", f"{ind}}}"])
            return
        lines.append(f"{ind}{'ROOT' if b.parents[j] < 0 else 'JOINT'} {b.names[j]}")
        lines.extend([f"{ind}{{", f"{ind}\tOFFSET {ox:.6f} {oy:.6f} {oz:.6f}", f"{ind}\tCHANNELS {len(b.channels[j])} {' '.join(b.channels[j])}"])
        for k in children[j]:
            emit(k, depth + 1)
        lines.append(f"{ind}}}")

    roots = [i for i, p in enumerate(b.parents) if p < 0]
    if len(roots) != 1:
        raise ValueError(f"a BVH hierarchy has one root, got {len(roots)}")
    emit(roots[0], 0)
    lines += ["MOTION", f"Frames: {b.motion.shape[0]}", f"Frame Time: {b.frame_time_s:.8f}"]
    body = "\n".join(" ".join(row) for row in np.char.mod("%.5f", b.motion).tolist())
    return "\n".join(lines) + "\n" + body + ("\n" if body else "")


def write_bvh(path: Path | str, b: BvhData) -> None:
    """Write ``b`` as a BVH file (atomically)."""
    atomic_write_bytes(Path(path), bvh_text(b).encode("ascii"))


def parse_bvh(text: str, source: str = "<bvh>") -> BvhData:
    """Parse BVH text (the subset every exporter writes); raises MocapError naming ``source``."""
    tokens = text.split()
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    stack: list[int] = []
    i = 0

    def need(tok: str) -> None:
        nonlocal i
        if i >= len(tokens) or tokens[i] != tok:
            got = tokens[i] if i < len(tokens) else "end of file"
            raise MocapError(f"{source}: BVH expected {tok!r}, got {got!r}")
        i += 1

    try:
        need("HIERARCHY")
        pending: int | None = None
        while i < len(tokens) and tokens[i] != "MOTION":
            t = tokens[i]
            if t in ("ROOT", "JOINT"):
                names.append(tokens[i + 1])
                parents.append(stack[-1] if stack else -1)
                offsets.append([0.0, 0.0, 0.0])
                channels.append(())
                pending = len(names) - 1
                i += 2
            elif t == "End":
                need("End")
                need("Site")
                names.append(f"{names[stack[-1]]}_end")
                parents.append(stack[-1])
                offsets.append([0.0, 0.0, 0.0])
                channels.append(())
                pending = len(names) - 1
            elif t == "{":
                if pending is None:
                    raise MocapError(f"{source}: BVH '{{' without a joint")
                stack.append(pending)
                pending = None
                i += 1
            elif t == "}":
                stack.pop()
                i += 1
            elif t == "OFFSET":
                offsets[stack[-1]] = [float(x) for x in tokens[i + 1 : i + 4]]
                i += 4
            elif t == "CHANNELS":
                n = int(tokens[i + 1])
                channels[stack[-1]] = tuple(tokens[i + 2 : i + 2 + n])
                i += 2 + n
            else:
                raise MocapError(f"{source}: unexpected BVH token {t!r}")
        need("MOTION")
        need("Frames:")
        n_frames = int(tokens[i])
        i += 1
        need("Frame")
        need("Time:")
        frame_time = float(tokens[i])
        i += 1
    except (IndexError, ValueError) as exc:
        raise MocapError(f"{source}: malformed BVH ({exc})") from None
    n_ch = sum(len(c) for c in channels)
    values = np.array(tokens[i:], dtype=np.float64)
    if values.size != n_frames * n_ch:
        raise MocapError(f"{source}: BVH motion has {values.size} values, expected {n_frames} frames x {n_ch} channels")
    return BvhData(tuple(names), tuple(parents), np.array(offsets, dtype=np.float64), tuple(channels), frame_time, values.reshape(n_frames, n_ch))


def read_bvh(path: Path | str) -> BvhData:
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as exc:
        raise MocapError(f"{path}: not a readable BVH file ({exc})") from None
    return parse_bvh(text, str(path))


def write_html(path: Path | str, fig) -> None:
    """Write a plotly figure as a self-contained HTML file (plotly.js embedded, works offline)."""
    atomic_write_bytes(Path(path), fig.to_html(include_plotlyjs=True, full_html=True, auto_play=False).encode("utf-8"))
