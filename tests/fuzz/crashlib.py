"""Kill writers at random points and check that the last committed revision is intact.

Writers: a first import, a re-import of a changed release, ``choreo grid insert``,
``choreo mocap clip add`` and ``choreo track-add``. Each runs in a forked child
that is SIGKILLed after a random delay within the time the write takes. Then:

* intact: the dataset opens, it is at the revision before or the one after, every
  table file and stored file the manifest and tables name exists with its checksum,
  and at the old revision the manifest is byte for byte the old one;
* next writer: the same command run again exits 0 (a first import finishes the
  job), and no temporary file of the killed writer is left.

``python tests/fuzz/crashlib.py --kills 67`` prints the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import multiprocessing as mp
import os
import random
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import fuzzlib


def _run_cli(argv: list[str]) -> None:
    from choreo.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        rc = main(argv)
    os._exit(rc)


def _intact(root: Path, before_manifest: bytes | None, before_rev: int | None) -> str | None:
    """None when the dataset is a complete committed revision, else what is wrong."""
    from choreo.dataset.store import Dataset, DatasetError, sha256_file

    if not (root / "dataset.json").exists():
        return None if before_rev is None else "the manifest is gone"
    try:
        ds = Dataset.open(root)
        m = ds.manifest()
    except DatasetError as exc:
        return f"does not open: {exc}"
    if before_rev is not None and m.revision not in (before_rev, before_rev + 1):
        return f"revision {m.revision}, expected {before_rev} or {before_rev + 1}"
    if before_rev is not None and m.revision == before_rev and (root / "dataset.json").read_bytes() != before_manifest:
        return "the manifest changed without a new revision"
    for name, e in m.tables.items():
        p = root / e.path
        if not p.is_file() or sha256_file(p) != e.sha256:
            return f"table file {e.path} missing or damaged"
    try:
        t = ds.read_tables(manifest=m)
    except DatasetError as exc:
        return f"tables do not read: {exc}"
    for table in ("tracks", "c3d_files"):
        for r in t[table].itertuples():
            if isinstance(r.sha256, str) and (not (root / r.path).is_file() or sha256_file(root / r.path) != r.sha256):
                return f"{table} file {r.path} missing or damaged"
    return None


def _tmp_left(root: Path) -> list[str]:
    return [str(p.relative_to(root)) for p in root.rglob("*.tmp*")]


@dataclass
class Figures:
    kills: int = 0
    killed_mid_write: int = 0  # the child was still running when killed
    intact: int = 0
    committed: int = 0  # of the intact: the kill came after the commit point
    tmp_left_by_kill: int = 0  # kills that left temporary files behind (the next writer must clean them)
    next_writer_ok: int = 0
    stray_tmp_after_next: int = 0
    problems: list[str] = field(default_factory=list)
    per_writer: dict[str, int] = field(default_factory=dict)

    def line(self) -> str:
        return (
            f"kills {self.kills} (mid-write {self.killed_mid_write}) / last committed revision intact {self.intact} "
            f"(new revision already committed {self.committed}) / kills leaving temp files {self.tmp_left_by_kill} / "
            f"next writer succeeded {self.next_writer_ok} / stray temp files after it {self.stray_tmp_after_next}"
        )


def run(n_kills: int, seed: int, work: Path, log=None) -> Figures:
    from choreo.dataset.recipes.choreonet import import_release

    rng = random.Random(seed)
    work = Path(work)
    release = fuzzlib.make_mini_release(work / "release")
    changed = work / "release2"  # a release that changed: one dance revised, one C3D file more
    shutil.copytree(release, changed)
    dances = json.loads((changed / "choreography" / "C.json").read_text())
    dances[0]["end_pos"] += 25
    (changed / "choreography" / "C.json").write_text(json.dumps(dances))
    shutil.copyfile(fuzzlib.RELEASE / "raw_c3d" / "ll_qq_03_3.c3d", changed / "raw_c3d" / "ll_qq_03_3.c3d")
    base = work / "base"
    import_release(release, base, decode_audio=False)
    from choreo.dataset.demo import build_demo

    demo = build_demo(work / "demo").root
    wav = work / "song.wav"
    _write_wav(wav)
    writers = {
        "first import": (None, lambda ds: ["import-choreonet", str(release), str(ds), "--no-decode"]),
        "re-import": (base, lambda ds: ["import-choreonet", str(changed), str(ds), "--no-decode"]),
        "grid insert": (demo, lambda ds: ["grid", str(ds), "demo-waltz", "insert", f"{rng.uniform(1, 30):.4f}"]),
        "clip add": (
            demo,
            lambda ds: [
                "mocap",
                "clip",
                "add",
                str(ds),
                f"clip{rng.randrange(10**6)}",
                "--cau",
                "W-1-1",
                "--c3d",
                "demo-W",
                "--start-frame",
                "0",
                "--end-frame",
                "40",
            ],
        ),
        "track-add": (
            demo,
            lambda ds: ["track-add", str(ds), str(_copy(wav, work / f"song{rng.randrange(10**6)}.wav")), "--type", "W"],
        ),
    }
    ctx = mp.get_context("fork")
    durations: dict[str, float] = {}
    for name, (template, cmd) in writers.items():  # how long each write takes, unkilled
        runs = []
        for _ in range(3):  # the shortest of three: a loaded machine stretches single runs
            ds = work / "measure"
            shutil.rmtree(ds, ignore_errors=True)
            if template is not None:
                shutil.copytree(template, ds)
            t0 = time.perf_counter()
            p = ctx.Process(target=_run_cli, args=(cmd(ds),))
            p.start()
            p.join(120)
            runs.append(time.perf_counter() - t0)
            assert p.exitcode == 0, f"{name} fails even unkilled (exit {p.exitcode})"
        durations[name] = min(runs)
    f = Figures()
    names = list(writers)
    for k in range(n_kills):
        name = names[k % len(names)]
        template, cmd = writers[name]
        ds = work / f"kill{k:03d}"
        if template is not None:
            shutil.copytree(template, ds)
        before = (ds / "dataset.json").read_bytes() if template is not None else None
        rev = json.loads(before)["revision"] if before else None
        argv = cmd(ds)
        p = ctx.Process(target=_run_cli, args=(argv,))
        p.start()
        time.sleep(rng.uniform(0, 0.9 * durations[name]))  # inside the write, most of the time
        alive = p.exitcode is None
        with contextlib.suppress(ProcessLookupError):
            os.kill(p.pid, signal.SIGKILL)
        p.join()
        f.kills += 1
        f.killed_mid_write += alive
        f.per_writer[name] = f.per_writer.get(name, 0) + 1
        problem = _intact(ds, before, rev)
        if problem is None:
            f.intact += 1
            if (ds / "dataset.json").exists() and before is not None and (ds / "dataset.json").read_bytes() != before:
                f.committed += 1
        else:
            f.problems.append(f"kill {k} ({name}, after {'mid-write' if alive else 'exit'}): {problem}")
        f.tmp_left_by_kill += bool(_tmp_left(ds)) if ds.exists() else 0
        q = ctx.Process(target=_run_cli, args=(cmd(ds),))  # the next write of the same kind
        q.start()
        q.join(120)
        if q.exitcode == 0 and _intact(ds, None, None) is None:
            f.next_writer_ok += 1
        else:
            f.problems.append(f"kill {k} ({name}): the next writer exited {q.exitcode}")
        left = _tmp_left(ds)
        f.stray_tmp_after_next += bool(left)
        if left:
            f.problems.append(f"kill {k} ({name}): temp files left after the next writer: {left[:3]}")
        if log:
            log(
                f"kill {k:3d} {name:12} {'mid-write' if alive else 'after exit'} intact={problem is None} "
                f"next={q.exitcode}"
            )
        shutil.rmtree(ds, ignore_errors=True)
    return f


def _copy(src: Path, dst: Path) -> Path:
    shutil.copyfile(src, dst)
    return dst


def _write_wav(path: Path) -> None:
    import numpy as np
    import soundfile as sf

    t = np.arange(int(12 * 22050)) / 22050
    sf.write(str(path), (0.2 * np.sin(2 * np.pi * 440 * t)).astype(np.float32), 22050)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kills", type=int, default=67)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args(argv)
    import tempfile

    with tempfile.TemporaryDirectory(prefix="choreo-crash-") as tmp:
        t0 = time.perf_counter()
        f = run(a.kills, a.seed, Path(tmp), log=print if a.verbose else None)
        print(f"crash (seed {a.seed}, {time.perf_counter() - t0:.0f} s): {f.line()}")
        print("per writer: " + ", ".join(f"{k} {v}" for k, v in f.per_writer.items()))
        for p in f.problems:
            print("  " + p)
    return 0 if f.intact == f.kills == f.next_writer_ok and not f.stray_tmp_after_next else 1


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    sys.exit(main())
