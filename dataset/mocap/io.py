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
* a file with fewer frames than its ``POINT:FRAMES`` parameter (truncated) is
  refused, because ezc3d silently returns only the frames it could read; where
  the header's frame range disagrees with the parameter, the parameter is used
  and the disagreement reported;
* labels that are not UTF-8 are read as Latin-1 (the standard says ASCII).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from choreo.dataset.store import DatasetError, atomic_output, atomic_write_bytes, open_regular, printable

UNIT_TO_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0}
MAX_READ_C3D_BYTES = 2 << 30  # the release's largest is about 30 MB


class MocapError(DatasetError):
    """A motion-capture file or request the toolkit cannot use (exit code 2); names the file."""


@dataclass(frozen=True, kw_only=True)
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
    notes: tuple[str, ...] = ()  # what the reader noticed and how it decided (e.g. header vs parameters)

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


def _raw_frame_counts(path: Path) -> tuple[tuple[int, int] | None, int | None]:
    """The frame range of the 512-byte header and the ``POINT:FRAMES`` parameter, as stored.

    Read from the bytes because ezc3d rewrites both to the frames it could read,
    which hides a truncation. Either is None when the file does not say (or says
    it in a way this parser does not know). Byte order follows the processor type
    in the first parameter block: 84 Intel, 85 DEC (little-endian, DEC floats), 86 MIPS (big-endian).
    """
    with open_regular(path, what="C3D file") as fh:
        head = fh.read(512)
        if len(head) < 512 or head[0] < 2:
            return None, None
        fh.seek((head[0] - 1) * 512)
        block = fh.read(4)
        if len(block) < 4 or block[3] not in (84, 85, 86):
            return None, None
        params = fh.read(max(0, block[2]) * 512 - 4)
    proc = block[3]
    e = ">" if proc == 86 else "<"
    first, last = struct.unpack(e + "2H", head[6:10])
    header = None if last == 0xFFFF else (first, last)
    groups: dict[int, str] = {}
    frames: int | None = None
    pos = 0
    for _ in range(10_000):  # records; a parameter section has a few hundred
        if pos + 2 > len(params):
            break
        n, gid = struct.unpack("bb", params[pos : pos + 2])
        n = abs(n)
        if n == 0:
            break
        name = params[pos + 2 : pos + 2 + n].decode("latin-1").upper()
        off_at = pos + 2 + n
        if off_at + 2 > len(params):
            break
        nxt = struct.unpack(e + "h", params[off_at : off_at + 2])[0]
        body = off_at + 2
        if gid < 0:
            groups[-gid] = name
        elif groups.get(gid) == "POINT" and name == "FRAMES" and body + 2 <= len(params):
            dtype, ndims = struct.unpack("bB", params[body : body + 2])
            data = params[body + 2 + ndims : body + 2 + ndims + 4]
            if dtype == 2 and len(data) >= 2:
                frames = struct.unpack(e + "H", data[:2])[0]  # written unsigned by writers that pass 32767
            elif dtype == 4 and len(data) == 4:
                if proc == 85:  # DEC F-float: swap the 16-bit halves, then IEEE single divided by 4
                    value = struct.unpack("<f", data[2:4] + data[0:2])[0] / 4.0
                else:
                    value = struct.unpack(e + "f", data)[0]
                frames = int(value) if math.isfinite(value) and 0 <= value < 2**31 else None
        if nxt <= 0:
            break
        pos = off_at + nxt
    return header, frames


def _param(group: dict, name: str, default=None):
    v = group.get(name, {}).get("value", [])
    return v[0] if len(v) else default


def _text(label: str) -> str:
    # C3D labels are ASCII by the standard; ezc3d hands over other bytes as
    # surrogates, which no table or terminal accepts. Legacy files use Latin-1.
    return (
        label.encode("utf-8", "surrogateescape").decode("utf-8", "replace")
        if _is_utf8(label)
        else label.encode("utf-8", "surrogateescape").decode("latin-1")
    )


def _is_utf8(label: str) -> bool:
    try:
        label.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def read_c3d(path: Path | str) -> MarkerData:
    """Read the point data of a C3D file, or raise :class:`MocapError` naming the file.

    The one C3D reader of the toolkit: ``choreo mocap add``, the release import,
    uploads and ``choreo validate`` all read files through it, so they agree on
    what a file holds. Where the header's frame range and the parameter section's
    ``POINT:FRAMES`` disagree, the parameter is trusted (as ezc3d and the C3D
    standard do) and the disagreement is reported in ``notes``; a file with fewer
    frames than ``POINT:FRAMES`` is truncated and refused.
    """
    import ezc3d

    path = Path(path)
    try:
        head = _head(path)
    except FileNotFoundError:
        raise MocapError(f"{path}: no such file") from None
    except DatasetError as exc:
        raise MocapError(str(exc)) from None
    # Byte 2 of every C3D file is 0x50; checking it first turns a non-C3D file into
    # a clear message instead of an ezc3d parser error.
    if len(head) < 2 or head[1] != 0x50:
        raise MocapError(f"{path}: not a C3D file (byte 2 is not 0x50)")
    if head[0] < 2:
        raise MocapError(
            f"{path}: not a readable C3D file (its header points the parameter section at block {head[0]})"
        )
    header, declared = _raw_frame_counts(path)
    header_n = None if header is None else max(0, header[1] - header[0] + 1)
    if declared == 0 or header_n == 0:
        raise MocapError(f"{path}: holds no frames (its header's frame range is empty)")
    try:
        c = ezc3d.c3d(str(path), extract_forceplat_data=False)
    except Exception as exc:  # ezc3d raises plain RuntimeError/ValueError/OSError for broken files
        raise MocapError(f"{path}: not a readable C3D file ({str(exc)[:200]})") from None
    params = c["parameters"]["POINT"]
    notes: list[str] = []
    try:
        rate = float(_param(params, "RATE", c["header"]["points"]["frame_rate"]))
    except (TypeError, ValueError, OverflowError) as exc:
        raise MocapError(f"{path}: unreadable POINT:RATE ({exc})") from None
    if not (math.isfinite(rate) and rate > 0):
        raise MocapError(f"{path}: point frame rate is {rate:g} Hz; a C3D file needs a positive POINT:RATE")
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, n_markers, n_frames)
    if pts.ndim != 3 or pts.shape[1] == 0:
        raise MocapError(f"{path}: holds no markers (POINT:USED is 0)")
    expected = declared if declared else header_n
    if expected is not None and pts.shape[2] < expected:
        raise MocapError(f"{path}: truncated: it declares {expected} frames but holds {pts.shape[2]}")
    if declared and pts.shape[2] > declared:
        pts = pts[:, :, :declared]
    if pts.shape[2] == 0:
        raise MocapError(f"{path}: holds no frames")
    if declared and header is not None and header_n != declared:
        notes.append(
            f"{path.name}: the header's frame range {header[0]}-{header[1]} ({header_n} frames) disagrees with "
            f"POINT:FRAMES ({declared}); the parameter section is used"
        )
    units_raw = params.get("UNITS", {}).get("value", ["mm"])
    units = (_text(str(units_raw[0])).strip() if len(units_raw) else "mm") or "mm"
    if units.lower() not in UNIT_TO_MM:
        raise MocapError(f"{path}: point units {printable(repr(units))} are not one of {sorted(UNIT_TO_MM)}")
    xyz = np.ascontiguousarray(pts[:3].transpose(2, 1, 0)) * UNIT_TO_MM[units.lower()]  # (n_frames, n_markers, 3) [mm]
    res = c["data"]["meta_points"]["residuals"]
    missing = ~np.isfinite(xyz).all(axis=2) | np.all(xyz == 0.0, axis=2)
    if res is not None and np.size(res):
        missing |= np.asarray(res)[0].T < 0
    xyz[missing] = np.nan
    if missing.all():
        raise MocapError(f"{path}: every marker is missing in every one of its {xyz.shape[0]} frames")
    stored = [str(s) for s in params.get("LABELS", {}).get("value", [])]
    bad = [i for i, lab in enumerate(stored) if not _is_utf8(lab)]
    if bad:
        notes.append(
            f"{path.name}: marker labels {bad[:10]} are not UTF-8 text (damaged, or a legacy encoding); read as Latin-1"
        )
    raw = tuple(_text(lab) for lab in stored)
    raw = raw + tuple(f"point{i}" for i in range(len(raw), xyz.shape[1]))
    raw = raw[: xyz.shape[1]]
    split = [split_label(r) for r in raw]
    labels = tuple(lab for _, lab in split)
    if len(set(labels)) < len(labels):
        labels = raw  # several subjects share labels: keep them apart by their prefixes
    subjects = {s for s, _ in split if s}
    subject = subjects.pop() if len(subjects) == 1 else None
    first = int(c["header"]["points"]["first_frame"])
    return MarkerData(
        source=path.name,
        labels=labels,
        raw_labels=raw,
        subject=subject,
        positions_mm=xyz,
        frame_rate_hz=rate,
        first_frame=max(first, 0),
        units=units,
        notes=tuple(notes),
    )


def _head(path: Path) -> bytes:
    with open_regular(path, MAX_READ_C3D_BYTES, "C3D file") as fh:
        return fh.read(2)


def write_c3d(
    path: Path | str, labels: list[str] | tuple[str, ...], positions_mm: np.ndarray, frame_rate_hz: float
) -> None:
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
    missing = ~np.all(np.isfinite(pos), axis=2)  # (n_frames, n_points)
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
        lines.extend(
            [
                f"{ind}{{",
                f"{ind}\tOFFSET {ox:.6f} {oy:.6f} {oz:.6f}",
                f"{ind}\tCHANNELS {len(b.channels[j])} {' '.join(b.channels[j])}",
            ]
        )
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
    return BvhData(
        tuple(names),
        tuple(parents),
        np.array(offsets, dtype=np.float64),
        tuple(channels),
        frame_time,
        values.reshape(n_frames, n_ch),
    )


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
