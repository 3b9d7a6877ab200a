"""A small release made from the real one: two Cha-cha dances, their music, two C3D files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

C3D_STEMS = ("mm_tg_02_1", "mm_tg_03_1")  # the second has marker gaps
DANCES = ("DANCE_C_1", "DANCE_C_6")
MP3_BYTES = 400_000  # the first ~25 s of each song: enough to probe, quick to decode


def make_mini_release(release: Path, dst: Path, mp3_bytes: int = MP3_BYTES) -> Path:
    (dst / "choreography").mkdir(parents=True)
    dances = [d for d in json.loads((release / "choreography" / "C.json").read_text()) if d["name"] in DANCES]
    (dst / "choreography" / "C.json").write_text(json.dumps(dances))
    lines = (release / "movement_interval.csv").read_bytes().split(b"\r\n")
    keep = [lines[0]] + [ln for ln in lines[1:] if ln.split(b",")[0].decode() in C3D_STEMS]
    (dst / "movement_interval.csv").write_bytes(b"\r\n".join(keep))
    (dst / "music" / "C").mkdir(parents=True)
    for d in dances:
        src = release / "music" / "C" / f"{d['dance_id']}.mp3"
        (dst / "music" / "C" / src.name).write_bytes(src.read_bytes()[:mp3_bytes])
    (dst / "raw_c3d").mkdir()
    for stem in C3D_STEMS:
        shutil.copyfile(release / "raw_c3d" / f"{stem}.c3d", dst / "raw_c3d" / f"{stem}.c3d")
    return dst


@pytest.fixture(scope="session")
def mini_template(release, tmp_path_factory) -> Path:
    return make_mini_release(release, tmp_path_factory.mktemp("mini") / "release")


@pytest.fixture
def mini(mini_template, tmp_path) -> Path:
    """A fresh, writable copy of the small release for one test."""
    dst = tmp_path / "release"
    shutil.copytree(mini_template, dst)
    return dst
