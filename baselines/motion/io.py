"""The files of the motion stage: the only module of :mod:`choreo.baselines.motion` that reads or writes them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np

from choreo.baselines.motion.clips import MotionError
from choreo.dataset.mocap.io import BvhData, write_bvh, write_c3d
from choreo.dataset.store import atomic_write_bytes, read_regular

RUN_FORMAT = "choreo-motion-run/1"  # run.json's "format" of a motion run (a CAU run's says 2)
RUN_FILE, WEIGHTS_FILE = "run.json", "weights.safetensors"


def write_run(out: Path, meta: dict, state: dict) -> None:
    """A run as ``weights.safetensors`` (the tensors of ``state``) and ``run.json`` (``meta``): data only, so a
    shared run cannot execute code on loading. The weights go first and ``run.json`` last, each atomically: a
    folder with a run.json holds the weights it describes."""
    from safetensors.torch import save

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / WEIGHTS_FILE, save({k: v.detach().contiguous() for k, v in state.items()}))
    atomic_write_bytes(out / RUN_FILE, json.dumps(meta, indent=1).encode("utf-8"))


def read_run(
    path: Path, run_format: str, what: str, train_hint: str, other_hint: str = ""
) -> tuple[dict, Callable[[], dict]]:
    """(``run.json`` of a run of ``run_format``, a function reading its weights); MotionError naming the file
    when the folder holds no such run (``what``: e.g. "a motion run"; ``train_hint``: how to make one;
    ``other_hint``: where a run of another format goes)."""
    d = Path(path)
    meta_p = d / RUN_FILE
    try:
        meta = json.loads(meta_p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MotionError(f"{d}: no {RUN_FILE}; {train_hint}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MotionError(f"{meta_p}: not a readable run file ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != run_format:
        raise MotionError(
            f"{meta_p}: not {what} of this toolkit (format "
            f"{meta.get('format') if isinstance(meta, dict) else None!r}, expected {run_format})"
            + (f"; {other_hint}" if other_hint else "")
        )

    def weights() -> dict:
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        try:
            return load_file(str(d / WEIGHTS_FILE))
        except FileNotFoundError:
            raise MotionError(f"{d / WEIGHTS_FILE}: missing; the run is incomplete") from None
        except (SafetensorError, OSError) as exc:
            raise MotionError(f"{d / WEIGHTS_FILE}: not readable safetensors weights ({exc})") from None

    return meta, weights


CHECKPOINT_FILE, CHECKPOINT_TENSORS = "checkpoint.json", "checkpoint.safetensors"


def write_checkpoint(out: Path, meta: dict, tensors: dict) -> None:
    """A training's state after an epoch, beside its run: tensors first, then the JSON (each atomically), so a
    ``checkpoint.json`` always describes the tensors next to it. Data only, as a run."""
    from safetensors.torch import save

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / CHECKPOINT_TENSORS, save({k: v.contiguous() for k, v in tensors.items()}))
    atomic_write_bytes(out / CHECKPOINT_FILE, json.dumps(meta, indent=1).encode("utf-8"))


def read_checkpoint(path: Path) -> tuple[dict, dict] | None:
    """(meta, tensors) of the checkpoint in run folder ``path``, or None when it has none; MotionError naming the
    file when it does not read."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    d = Path(path)
    if not (d / CHECKPOINT_FILE).is_file():
        return None
    try:
        meta = json.loads((d / CHECKPOINT_FILE).read_text(encoding="utf-8"))
        tensors = load_file(str(d / CHECKPOINT_TENSORS))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, SafetensorError) as exc:
        raise MotionError(
            f"{d / CHECKPOINT_FILE}: the checkpoint does not read ({exc}); delete it to start over"
        ) from None
    return meta, tensors


def write_json(path: Path, data: dict) -> None:
    """A JSON file (atomically), e.g. a run's ``junctions.json`` evaluation table."""
    atomic_write_bytes(Path(path), (json.dumps(data, indent=1) + "\n").encode("utf-8"))


def read_json(path: Path) -> dict | None:
    """A JSON file written by :func:`write_json`, or None when it is absent or unreadable."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def is_motion_run(path: Path) -> bool:
    """Whether ``path`` holds the run.json of a motion run; reads only that file (no model, no torch)."""
    try:
        meta = json.loads((Path(path) / RUN_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(meta, dict) and meta.get("format") == RUN_FORMAT


AUDIO_MIME = {
    ".mp3": "audio/mpeg",
    ".wav": "audio/wav",
    ".ogg": "audio/ogg",
    ".flac": "audio/flac",
    ".m4a": "audio/mp4",
}
MAX_EMBEDDED_AUDIO_BYTES = 200 << 20  # a page embeds the music; a song is a few MB

SEQUENCE_FILE, BVH_FILE, C3D_FILE, PAGE_FILE = "sequence.json", "dance.bvh", "joints.c3d", "dance.html"
VIDEO_ENCODER = "libx264 (H.264) with AAC audio, by the ffmpeg that imageio-ffmpeg ships"


def read_music_bytes(path: Path) -> tuple[bytes, str]:
    """The music file's bytes and its MIME type, for embedding in the player page."""
    path = Path(path)
    mime = AUDIO_MIME.get(path.suffix.lower())
    if mime is None:
        raise MotionError(
            f"{path}: the player page embeds {sorted(AUDIO_MIME)} audio, not {path.suffix or 'a file without suffix'}"
        )
    try:
        return read_regular(path, MAX_EMBEDDED_AUDIO_BYTES, "music file"), mime
    except OSError as exc:
        raise MotionError(f"{path}: cannot read the music file ({exc.strerror or exc})") from None


def write_synthesis(
    out: Path,
    sequence: list[dict],
    bvh: BvhData,
    joints: tuple[str, ...],
    centres_mm: np.ndarray,
    fps: float,
    page: str,
) -> dict[str, Path]:
    """Write the sequence JSON, BVH, C3D of joint centres and the player page into ``out``; returns name -> path."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise MotionError(f"{out}: exists and is not a directory; give a directory for the synthesized files")
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        k: out / v for k, v in (("sequence", SEQUENCE_FILE), ("bvh", BVH_FILE), ("c3d", C3D_FILE), ("page", PAGE_FILE))
    }
    atomic_write_bytes(paths["sequence"], (json.dumps(sequence, indent=1) + "\n").encode("utf-8"))
    write_bvh(paths["bvh"], bvh)
    write_c3d(paths["c3d"], list(joints), centres_mm, fps)
    atomic_write_bytes(paths["page"], page.encode("utf-8"))
    return paths


def write_video(path: Path, frames, size: tuple[int, int], fps: float, music: Path) -> Path:
    """Encode ``frames`` (RGB uint8, ``size`` = (width, height)) to an MP4 at ``fps`` with ``music`` muxed from its
    start (:data:`VIDEO_ENCODER`), written to a temporary name and renamed, so a failed encode leaves no file.

    The music is cut where the frames end. Raises MotionError when no encoder runs or it fails.
    """
    import os
    import tempfile

    try:
        import imageio_ffmpeg
    except ModuleNotFoundError:
        raise MotionError(
            f"{path}: --video needs an encoder: pip install imageio-ffmpeg (it ships ffmpeg); the other files "
            "are written"
        ) from None
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp.mp4", dir=path.parent)
    os.close(fd)
    try:
        writer = imageio_ffmpeg.write_frames(
            tmp,
            size,
            fps=fps,
            codec="libx264",
            macro_block_size=1,
            audio_path=str(music),
            audio_codec="aac",
            output_params=["-shortest"],
        )
        writer.send(None)  # starts ffmpeg
        for frame in frames:
            writer.send(frame)
        writer.close()
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # as any file written here (mkstemp makes it private)
        os.replace(tmp, path)
    except (OSError, RuntimeError) as exc:
        raise MotionError(
            f"{path}: the video encoder failed ({str(exc).strip()[-300:]}); the other files are written"
        ) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
