"""A seeded fuzz run over mutated releases, C3D and audio files, Parquet tables and manifests.

Each case mutates a copy of a small release (or of a dataset imported from it),
then runs the commands a user would (import, validate, export, mocap gaps) in a
forked child with a time limit. Outcomes per case:

* clean: every command exited 0, 1, 2 or 3 with no traceback;
* exit 4: a command reported an internal error, or the child died;
* hang: the child ran past the time limit and was killed;
* outside: a file appeared or changed outside the case's own folder, or a secret
  file outside the release (reachable only through a planted link) was copied in.

``python tests/fuzz/fuzzlib.py --cases 200 --seed 1`` runs it from the command line;
``tests/fuzz/test_fuzz.py`` runs a shorter seeded run in CI.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import multiprocessing as mp
import os
import random
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
RELEASE = Path(os.environ.get("CHOREONET_RELEASE", REPO.parent / "shared" / "choreonet"))
C3D_STEMS = ("mm_tg_02_1", "mm_tg_03_1")
DANCES = ("DANCE_C_1", "DANCE_C_6")
MP3_BYTES = 200_000
CASE_TIMEOUT_S = 60.0
HOSTILE_JSON = [
    "1e30",
    "-1",
    '"x"',
    "null",
    "9" * 5000,
    "[]",
    "{}",
    "1.5",
    "true",
    '"\\u001b[2J\\u0000"',
    "[" * 50_000 + "]" * 50_000,
    '"../../../escaped"',
    "-1e308",
    "2147483648",
]
HOSTILE_CELLS = [
    "",
    "nan",
    "inf",
    "-inf",
    "1e20",
    "-5",
    "0",
    "../../x",
    "a b",
    "9" * 5000,
    "\x00",
    "\x1b[31m",
    "1e-320",
    "2.5",
]


def make_mini_release(dst: Path, release: Path = RELEASE) -> Path:
    """Two Cha-cha dances of the real release, the start of their music, two C3D files."""
    (dst / "choreography").mkdir(parents=True)
    dances = [d for d in json.loads((release / "choreography" / "C.json").read_text()) if d["name"] in DANCES]
    (dst / "choreography" / "C.json").write_text(json.dumps(dances))
    lines = (release / "movement_interval.csv").read_bytes().split(b"\r\n")
    keep = [lines[0]] + [ln for ln in lines[1:] if ln.split(b",")[0].decode() in C3D_STEMS]
    (dst / "movement_interval.csv").write_bytes(b"\r\n".join(keep))
    (dst / "music" / "C").mkdir(parents=True)
    for d in dances:
        src = release / "music" / "C" / f"{d['dance_id']}.mp3"
        (dst / "music" / "C" / src.name).write_bytes(src.read_bytes()[:MP3_BYTES])
    (dst / "raw_c3d").mkdir()
    for stem in C3D_STEMS:
        shutil.copyfile(release / "raw_c3d" / f"{stem}.c3d", dst / "raw_c3d" / f"{stem}.c3d")
    return dst


# -- mutations ----------------------------------------------------------------------------------


def _flip(data: bytes, rng: random.Random, n: int | None = None, lo: int = 0) -> bytes:
    b = bytearray(data)
    for _ in range(n or rng.randint(1, 8)):
        if len(b) > lo:
            b[rng.randrange(lo, len(b))] ^= 1 << rng.randrange(8)
    return bytes(b)


def _files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file() and not p.is_symlink())


def mutate_release(rel: Path, rng: random.Random, secrets: dict[str, Path], fuzz_root: Path) -> str:
    kind = rng.choice(
        [
            "json_value",
            "json_bytes",
            "csv_cell",
            "csv_bytes",
            "c3d_bytes",
            "c3d_header",
            "c3d_cut",
            "audio",
            "special",
            "special",
            "truncate",
        ]
    )
    if kind == "json_value":
        p = rel / "choreography" / "C.json"
        text = p.read_text()
        key = rng.choice(["dance_id", "start_pos", "end_pos", "name", "dance_type", "movements", "durations"])
        dances = json.loads(text)
        i = rng.randrange(len(dances))
        old = json.dumps(dances[i][key])
        p.write_text(text.replace(f'"{key}": {old}', f'"{key}": {rng.choice(HOSTILE_JSON)}', 1))
        return f"{kind}:{key}"
    if kind == "json_bytes":
        p = rel / "choreography" / "C.json"
        p.write_bytes(_flip(p.read_bytes(), rng))
        return kind
    if kind == "csv_cell":
        p = rel / "movement_interval.csv"
        lines = p.read_bytes().split(b"\r\n")
        i = rng.randrange(1, len(lines))
        cells = lines[i].split(b",")
        j = rng.randrange(len(cells))
        cells[j] = rng.choice(HOSTILE_CELLS).encode()
        lines[i] = b",".join(cells)
        p.write_bytes(b"\r\n".join(lines))
        return f"{kind}:{j}"
    if kind == "csv_bytes":
        p = rel / "movement_interval.csv"
        p.write_bytes(_flip(p.read_bytes(), rng))
        return kind
    c3d = rel / "raw_c3d" / f"{rng.choice(C3D_STEMS)}.c3d"
    if kind == "c3d_bytes":
        c3d.write_bytes(_flip(c3d.read_bytes(), rng, rng.randint(1, 40)))
        return kind
    if kind == "c3d_header":  # the header and the first parameter blocks, where the structure lives
        data = c3d.read_bytes()
        b = bytearray(data)
        for _ in range(rng.randint(1, 6)):
            b[rng.randrange(0, 4096)] = rng.choice([0, 1, 0x50, 0x7F, 0x80, 0xFF, rng.randrange(256)])
        c3d.write_bytes(bytes(b))
        return kind
    if kind == "c3d_cut":
        data = c3d.read_bytes()
        c3d.write_bytes(data[: rng.randrange(0, len(data))])
        return kind
    if kind == "audio":
        p = rel / "music" / "C" / rng.choice(["1.mp3", "6.mp3"])
        data = p.read_bytes()
        p.write_bytes(
            rng.choice(
                [
                    data[: rng.randrange(0, len(data))],
                    _flip(data, rng, 50),
                    b"",
                    b"ID3" + b"\x00" * 100,
                    b"not audio" * 99,
                ]
            )
        )
        return kind
    if kind == "truncate":
        p = rng.choice([rel / "choreography" / "C.json", rel / "movement_interval.csv"])
        data = p.read_bytes()
        p.write_bytes(data[: rng.randrange(0, len(data))])
        return kind
    # special files where a regular file should be
    where = rng.choice(
        [
            "raw_c3d/extra.c3d",
            f"raw_c3d/{C3D_STEMS[0]}.c3d",
            "music/C/1.mp3",
            "movement_interval.csv",
            "choreography/C.json",
            "choreography/W.json",
        ]
    )
    what = rng.choice(["link_secret", "link_secret", "dev_zero", "fifo", "dir", "broken", "link_dir"])
    p = rel / where
    if p.exists() or p.is_symlink():
        p.unlink()
    if what == "link_secret":
        p.symlink_to(secrets[Path(where).suffix])
    elif what == "dev_zero":
        p.symlink_to("/dev/zero")
    elif what == "fifo":
        os.mkfifo(p)
    elif what == "dir":
        p.mkdir()
    elif what == "broken":
        p.symlink_to(fuzz_root / "no-such-file")
    else:
        shutil.rmtree(rel / "raw_c3d")
        (rel / "raw_c3d").symlink_to(secrets[".c3d"].parent)
    return f"special:{what}:{where}"


def mutate_dataset(ds_root: Path, rng: random.Random, k: int, fuzz_root: Path) -> str:
    import pyarrow.parquet as pq

    from choreo.dataset.schema import to_arrow

    m_path = ds_root / "dataset.json"
    m = json.loads(m_path.read_text())
    kind = rng.choice(
        ["manifest_value", "manifest_bytes", "table_bytes", "table_value", "table_value", "stored_file", "lock"]
    )
    if kind == "manifest_value":
        t = rng.choice(sorted(m["tables"]))
        f = rng.choice(["path", "rows", "sha256", "bytes"])
        m["tables"][t][f] = json.loads(
            rng.choice(
                [
                    '"../../../escaped"',
                    '"/etc/passwd"',
                    "-1",
                    "1e30",
                    "99999999999",
                    '"tables/x.0123456789abcdef.parquet"',
                    "null",
                    "[]",
                ]
            )
        )
        if rng.random() < 0.3:
            m[rng.choice(["revision", "format_version"])] = rng.choice([-1, 2**63, "x", None])
        m_path.write_text(json.dumps(m))
        return f"{kind}:{t}.{f}"
    if kind == "manifest_bytes":
        data = m_path.read_bytes()
        m_path.write_bytes(rng.choice([_flip(data, rng), data[: rng.randrange(len(data))], b"[" * 100_000]))
        return kind
    if kind == "table_bytes":
        t = rng.choice(sorted(m["tables"]))
        p = ds_root / m["tables"][t]["path"]
        data = p.read_bytes()
        p.chmod(0o644)
        p.write_bytes(rng.choice([_flip(data, rng, rng.randint(1, 20)), data[: rng.randrange(len(data))]]))
        return f"{kind}:{t}"
    if kind == "table_value":
        table, col, values = rng.choice(
            [
                ("c3d_files", "c3d_id", [f"../../../escaped_{k}", f"{fuzz_root}/escaped_abs_{k}", "a/b", ".x", "x:y"]),
                ("c3d_files", "path", ["../../outside/secret.c3d", "/etc/hostname", "c3d/../../x"]),
                ("tracks", "path", ["../../outside/secret.mp3", "/dev/zero"]),
                ("tracks", "dance_type", ["../../x", "Q"]),
                ("choreographies", "dance_type", [f"../../../escaped_{k}", "Z"]),
                ("choreographies", "name", ["\x1b[2J", "a/b"]),
                ("clips", "c3d_id", [f"../../escaped_{k}", "nope"]),
                ("clips", "cau", ["C-1-1,evil\r\n", "NIL"]),
                ("steps", "n_beats", [-1, 0, 2**40]),
                ("clips", "start_frame", [float("nan"), -1e300, 1e300]),
            ]
        )
        entry = m["tables"][table]
        df = pq.read_table(ds_root / entry["path"]).to_pandas()
        if len(df):
            df[col] = df[col].astype(object)
            df.loc[rng.randrange(len(df)), col] = rng.choice(values)
        buf = io.BytesIO()
        try:
            pq.write_table(to_arrow(table, df), buf)
        except Exception:  # a value the schema cannot even hold: written as a hand edit would
            import pyarrow as pa

            buf = io.BytesIO()
            pq.write_table(pa.Table.from_pandas(df, preserve_index=False), buf)
        data = buf.getvalue()
        digest = hashlib.sha256(data).hexdigest()
        rel = f"tables/{table}.{digest[:16]}.parquet"
        (ds_root / rel).write_bytes(data)
        m["tables"][table] = {"path": rel, "rows": len(df), "sha256": digest, "bytes": len(data)}
        m_path.write_text(json.dumps(m))
        return f"{kind}:{table}.{col}"
    if kind == "stored_file":
        files = [p for p in (ds_root / "audio").iterdir()] + [p for p in (ds_root / "c3d").iterdir()]
        p = rng.choice(files)
        what = rng.choice(["fifo", "delete", "cut", "flip", "dir", "link_zero"])
        data = p.read_bytes()
        p.chmod(0o644)
        p.unlink()
        if what == "fifo":
            os.mkfifo(p)
        elif what == "cut":
            p.write_bytes(data[: rng.randrange(len(data))])
        elif what == "flip":
            p.write_bytes(_flip(data, rng, 30))
        elif what == "dir":
            p.mkdir()
        elif what == "link_zero":
            p.symlink_to("/dev/zero")
        return f"{kind}:{what}:{p.parent.name}"
    lock = ds_root / ".dataset.lock"
    if lock.exists():
        lock.unlink()
    rng.choice([lambda: lock.mkdir(), lambda: os.mkfifo(lock), lambda: lock.symlink_to("/dev/zero")])()
    return kind


# -- running a case -----------------------------------------------------------------------------


def _commands(case: Path, mode: str) -> list[list[str]]:
    ds, out = str(case / "ds"), str(case / "out" / "release")
    cmds = [] if mode == "dataset" else [["import-choreonet", str(case / "release"), ds]]
    return cmds + [["validate", ds], ["export-choreonet", ds, out], ["mocap", "gaps", ds]]


def _child(case: Path, mode: str, result: Path) -> None:
    from choreo.cli import main

    codes = []
    for cmd in _commands(case, mode):
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            rc = main(cmd)
        codes.append(
            {"cmd": cmd[0], "rc": rc, "traceback": "Traceback" in err.getvalue(), "err": err.getvalue()[-300:]}
        )
    result.write_text(json.dumps(codes))
    os._exit(0)


def _snapshot(root: Path, skip: Path) -> dict[str, tuple[int, float]]:
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        if Path(dirpath) == skip or skip in Path(dirpath).parents:
            dirnames[:] = []
            continue
        for name in filenames + [d for d in dirnames if os.path.islink(os.path.join(dirpath, d))]:
            p = os.path.join(dirpath, name)
            with contextlib.suppress(FileNotFoundError):
                st = os.lstat(p)
                out[p] = (st.st_size, st.st_mtime)
    return out


def _hashes(root: Path) -> set[str]:
    found = set()
    for p in _files(root):
        with contextlib.suppress(OSError):
            if p.stat().st_size < 50 << 20:
                found.add(hashlib.sha256(p.read_bytes()).hexdigest())
    return found


@dataclass
class Figures:
    cases: int = 0
    clean: int = 0  # every command exited 0, 1, 2 or 3, no traceback
    refusals: int = 0  # clean outcomes where the mutated input was refused with a message (exit 2 or 3)
    accepted: int = 0  # clean outcomes where it was harmless or reported as findings (exit 0 or 1)
    exit4: int = 0
    hangs: int = 0
    outside: int = 0
    kinds: dict[str, int] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    def line(self) -> str:
        return (
            f"cases {self.cases} / clean refusals {self.refusals} (accepted or reported as findings {self.accepted}) / "
            f"exit 4 {self.exit4} / hangs {self.hangs} / files outside {self.outside}"
        )


def run(n_cases: int, seed: int, work: Path, timeout_s: float = CASE_TIMEOUT_S, log=None) -> Figures:
    """Run ``n_cases`` seeded cases under ``work`` and return the figures."""
    from choreo.dataset.recipes.choreonet import import_release

    rng = random.Random(seed)
    work = Path(work)
    template = make_mini_release(work / "template" / "release")
    ds_template = work / "template" / "ds"
    import_release(template, ds_template)
    outside = work / "outside"
    outside.mkdir()
    secrets = {}
    for suffix, src in (
        (".c3d", template / "raw_c3d" / f"{C3D_STEMS[0]}.c3d"),
        (".mp3", template / "music" / "C" / "1.mp3"),
        (".json", template / "choreography" / "C.json"),
        (".csv", template / "movement_interval.csv"),
    ):
        data = bytearray(src.read_bytes())
        data[-1] ^= 0x01  # unique content: the secret is recognisable wherever it is copied
        secrets[suffix] = outside / f"secret{suffix}"
        secrets[suffix].write_bytes(bytes(data))
    secret_hashes = {hashlib.sha256(p.read_bytes()).hexdigest() for p in secrets.values()}
    figures = Figures()
    ctx = mp.get_context("fork")
    for k in range(n_cases):
        case = work / f"case{k:04d}"
        case.mkdir()
        mode = "release" if rng.random() < 0.6 else "dataset"
        shutil.copytree(template, case / "release", symlinks=True)
        if mode == "release":
            kind = mutate_release(case / "release", rng, secrets, work)
        else:
            shutil.copytree(ds_template, case / "ds", symlinks=True)
            kind = mutate_dataset(case / "ds", rng, k, work)
        before = _snapshot(work, case)
        result = case / "result.json"
        p = ctx.Process(target=_child, args=(case, mode, result))
        t0 = time.perf_counter()
        p.start()
        p.join(timeout_s)
        hung = p.is_alive()
        if hung:
            p.kill()
            p.join()
        after = _snapshot(work, case)
        figures.cases += 1
        figures.kinds[kind.split(":")[0]] = figures.kinds.get(kind.split(":")[0], 0) + 1
        changed = sorted(set(after.items()) ^ set(before.items()))
        leaked = bool(secret_hashes & (_hashes(case / "ds") | _hashes(case / "out")))
        codes = json.loads(result.read_text()) if result.exists() else []
        bad = [c for c in codes if c["rc"] not in (0, 1, 2, 3) or c["traceback"]]
        if hung:
            figures.hangs += 1
            figures.problems.append(
                f"case {k} {kind}: hang after {time.perf_counter() - t0:.0f} s ({[c['cmd'] for c in codes]} done)"
            )
        elif p.exitcode != 0 or bad:
            figures.exit4 += 1
            figures.problems.append(
                f"case {k} {kind}: "
                + (
                    "child died"
                    if p.exitcode != 0
                    else "; ".join(f"{c['cmd']} exit {c['rc']}: {c['err'].strip()[-200:]}" for c in bad)
                )
            )
        else:
            figures.clean += 1
            refused = any(
                c["rc"] in (2, 3) for c in codes[: 1 if mode == "release" else 2]
            )  # import; or validate, export
            figures.refusals += refused
            figures.accepted += not refused
        if changed or leaked:
            figures.outside += 1
            figures.problems.append(
                f"case {k} {kind}: outside: {[c[0] for c in changed][:5]}{' secret copied in' if leaked else ''}"
            )
        if log:
            log(
                f"case {k:4d} {mode:7} {kind:40.40} "
                + " ".join(f"{c['cmd']}={c['rc']}" for c in codes)
                + (" HANG" if hung else "")
            )
        shutil.rmtree(case, ignore_errors=True)
        if case.exists():  # a FIFO or odd file: remove what rmtree left
            os.system(f"rm -rf '{case}'")
    return figures


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args(argv)
    import tempfile

    sys.path.insert(0, str(REPO))
    with tempfile.TemporaryDirectory(prefix="choreo-fuzz-") as tmp:
        t0 = time.perf_counter()
        f = run(a.cases, a.seed, Path(tmp), log=print if a.verbose else None)
        print(f"fuzz (seed {a.seed}, {time.perf_counter() - t0:.0f} s): {f.line()}")
        print("mutation kinds: " + ", ".join(f"{k} {v}" for k, v in sorted(f.kinds.items())))
        for p in f.problems:
            print("  " + p)
    return 0 if not (f.exit4 or f.hangs or f.outside) else 1


if __name__ == "__main__":
    sys.exit(main())
