"""Import reads only regular files inside the release, probes before it stores, and leaves nothing on failure."""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import pytest
from tamper import files_under

from choreo.cli import main
from choreo.dataset.recipes.choreonet import IMPORT_MARKER, import_release
from choreo.dataset.store import ConflictError, Dataset, DatasetError


def _import(mini: Path, dst: Path, *extra: str) -> int:
    return main(["import-choreonet", str(mini), str(dst), "--no-decode", *extra])


def _with_timeout(fn, seconds: float = 20.0):
    """Run ``fn`` in a thread; fail (instead of hanging the suite) if it blocks."""
    out: dict = {}
    th = threading.Thread(target=lambda: out.setdefault("rc", fn()), daemon=True)
    th.start()
    th.join(seconds)
    assert not th.is_alive(), f"blocked for more than {seconds} s"
    return out["rc"]


def test_a_link_out_of_the_release_is_refused_and_nothing_is_copied(mini, tmp_path, capsys):
    secret = tmp_path / "secret.c3d"
    secret.write_bytes((mini / "raw_c3d" / "mm_tg_02_1.c3d").read_bytes())
    (mini / "raw_c3d" / "extra.c3d").symlink_to(secret)
    rc = _import(mini, tmp_path / "ds")
    err = capsys.readouterr().err
    assert rc == 2
    assert "extra.c3d: is a link to" in err and "outside the release" in err and "--follow-links" in err
    assert not (tmp_path / "ds").exists()


def test_follow_links_reads_a_link_out_when_asked(mini, tmp_path):
    secret = tmp_path / "outside.c3d"
    secret.write_bytes((mini / "raw_c3d" / "mm_tg_02_1.c3d").read_bytes())
    (mini / "raw_c3d" / "extra.c3d").unlink(missing_ok=True)
    (mini / "raw_c3d" / "extra.c3d").symlink_to(secret)
    assert _import(mini, tmp_path / "ds", "--follow-links") == 0
    assert "extra" in set(Dataset.open(tmp_path / "ds").read("c3d_files")["c3d_id"])


def test_a_link_inside_the_release_is_read(mini, tmp_path):
    (mini / "raw_c3d" / "alias.c3d").symlink_to(mini / "raw_c3d" / "mm_tg_02_1.c3d")
    assert _import(mini, tmp_path / "ds") == 0


@pytest.mark.parametrize(
    "where", ["raw_c3d/mm_tg_02_1.c3d", "music/C/1.mp3", "movement_interval.csv", "choreography/C.json"]
)
@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "directory"])
def test_special_files_are_refused_without_blocking(mini, tmp_path, capsys, where, kind):
    p = mini / where
    p.unlink()
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "dev_zero":
        p.symlink_to("/dev/zero")
    else:
        p.mkdir()
    rc = _with_timeout(lambda: _import(mini, tmp_path / "ds", "--follow-links"))
    err = capsys.readouterr().err
    assert rc == 2, err
    assert where.split("/")[-1] in err
    assert {"fifo": "FIFO", "dev_zero": "device", "directory": "directory"}[kind] in err
    assert not (tmp_path / "ds").exists()


def test_oversized_csv_is_refused_before_it_is_read(mini, tmp_path, capsys, monkeypatch):
    import choreo.dataset.recipes.choreonet as rec

    monkeypatch.setattr(rec, "MAX_CSV_BYTES", 100)
    assert _import(mini, tmp_path / "ds") == 2
    assert "over the limit of 100 bytes" in capsys.readouterr().err


def test_validate_does_not_hang_on_a_fifo_in_audio(mini, tmp_path, capsys):
    dst = tmp_path / "ds"
    assert _import(mini, dst) == 0
    ds = Dataset.open(dst)
    rel = ds.read("tracks")["path"].dropna().iloc[0]
    (dst / rel).unlink()
    os.mkfifo(dst / rel)
    capsys.readouterr()
    rc = _with_timeout(lambda: main(["validate", str(dst)]))
    out = capsys.readouterr().out
    assert rc == 1
    assert "file.not_regular" in out and "FIFO" in out


def test_a_broken_c3d_leaves_nothing_in_the_dataset(mini, tmp_path, capsys):
    """Probe first, store after: an import that exits 2 stores no audio or C3D file."""
    dst = tmp_path / "ds"
    assert _import(mini, dst) == 0
    before = files_under(dst)
    rev = Dataset.open(dst).manifest().revision
    # a new song and a new, broken C3D file
    (mini / "music" / "C" / "1.mp3").write_bytes((mini / "music" / "C" / "1.mp3").read_bytes()[:300_000])
    good = (mini / "raw_c3d" / "mm_tg_02_1.c3d").read_bytes()
    (mini / "raw_c3d" / "broken.c3d").write_bytes(good[: len(good) // 2])
    capsys.readouterr()
    assert _import(mini, dst) == 2
    assert "broken.c3d: truncated" in capsys.readouterr().err
    assert files_under(dst) - before <= {".dataset.lock"}
    assert Dataset.open(dst).manifest().revision == rev


def test_a_failed_first_import_removes_only_its_own_directory(mini, tmp_path):
    good = (mini / "raw_c3d" / "mm_tg_02_1.c3d").read_bytes()
    (mini / "raw_c3d" / "broken.c3d").write_bytes(good[:5000])
    dst = tmp_path / "new"
    dst.mkdir()  # an empty directory the user chose: it stays, empty
    with pytest.raises(DatasetError, match="broken.c3d"):
        import_release(mini, dst, decode_audio=False)
    assert dst.is_dir() and list(dst.iterdir()) == []


def test_a_first_import_holds_the_lock_so_no_other_writer_commits_into_it(mini, tmp_path, monkeypatch):
    """A writer arriving during a first import waits for it (or gets exit 3), and never loses its commit."""
    import choreo.dataset.recipes.choreonet as rec

    dst = tmp_path / "ds"
    entered = threading.Event()
    real = rec._store_and_commit

    def slow(*args, **kw):
        entered.set()
        time.sleep(1.0)
        return real(*args, **kw)

    monkeypatch.setattr(rec, "_store_and_commit", slow)
    th = threading.Thread(target=lambda: import_release(mini, dst, decode_audio=False))
    th.start()
    assert entered.wait(30)
    # the dataset exists (revision 0) but the import holds its lock: the other writer cannot commit into it
    assert Dataset.open(dst).manifest().revision == 0
    with pytest.raises(ConflictError, match="held the dataset lock"):
        with Dataset(dst).transaction("other writer", timeout_s=0.2) as txn:
            txn.write("caus", txn.read("caus"))
    th.join()
    assert Dataset.open(dst).manifest().revision == 1


def test_first_import_refuses_a_directory_another_writer_holds(mini, tmp_path):
    from filelock import FileLock

    dst = tmp_path / "ds"
    dst.mkdir()
    (dst / IMPORT_MARKER).write_text("{}")
    lock = FileLock(str(dst / ".dataset.lock"))
    with lock:
        rc = _with_timeout(lambda: _import(mini, dst))
    assert rc == 3


def test_a_rerun_after_a_killed_first_import_finishes_the_job(mini, tmp_path, capsys):
    """What a kill between the lock and the first commit leaves: marker, lock, tables/ and stray temp files."""
    dst = tmp_path / "ds"
    (dst / "tables").mkdir(parents=True)
    (dst / IMPORT_MARKER).write_text(json.dumps({"source": str(mini)}))
    (dst / ".dataset.lock").write_text("")
    (dst / "tables" / ".tracks.abc.parquet.999999.x1y2.tmp").write_bytes(b"half")  # pid 999999: gone
    (dst / "tables" / "tracks.0123456789abcdef.parquet").write_bytes(b"an unreferenced table file")
    assert _import(mini, dst) == 0, capsys.readouterr().err
    ds = Dataset.open(dst)
    assert len(ds.read("choreographies")) == 2
    assert not (dst / IMPORT_MARKER).exists()
    assert not list((dst / "tables").glob("*.tmp"))
    assert not (dst / "tables" / "tracks.0123456789abcdef.parquet").exists()


def test_a_directory_with_foreign_content_is_still_refused(mini, tmp_path, capsys):
    dst = tmp_path / "ds"
    dst.mkdir()
    (dst / "notes.txt").write_text("mine")
    assert _import(mini, dst) == 2
    assert "is not empty and holds no dataset" in capsys.readouterr().err
    assert (dst / "notes.txt").read_text() == "mine"
