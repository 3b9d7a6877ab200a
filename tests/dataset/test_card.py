"""The dataset folder explains itself: file modes, the README.md card, other tools reading the tables."""

import stat
import subprocess
import sys

import duckdb
import pytest

from choreo.dataset.card import END_MARK
from choreo.dataset.choreography import StepSpec, save_revision
from choreo.dataset.store import Dataset

CHOREO = [sys.executable, "-m", "choreo"]


def _modes(root):
    return {
        p.relative_to(root).as_posix(): stat.S_IMODE(p.stat().st_mode) for p in root.rglob("*") if not p.is_symlink()
    }


@pytest.mark.parametrize(
    "umask, file_mode, dir_mode", [(0o022, 0o644, 0o755), (0o002, 0o664, 0o775), (0o077, 0o600, 0o700)]
)
@pytest.mark.slow
def test_files_follow_the_umask(tmp_path, umask, file_mode, dir_mode):
    # In a child process: the umask is process-wide and the test must not change pytest's.
    code = (
        f"import os; os.umask({umask:#o}); from choreo.dataset.demo import build_demo; "
        f"build_demo(__import__('pathlib').Path({str(tmp_path / 'ds')!r}))"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    out = tmp_path / "out"
    code = (
        f"import os; os.umask({umask:#o}); from choreo.dataset.recipes.choreonet import export_release; from "
        "choreo.dataset.store "
        "import Dataset; "
        f"export_release(Dataset({str(tmp_path / 'ds')!r}), __import__('pathlib').Path({str(out)!r}))"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    for root in (tmp_path / "ds", out):
        modes = _modes(root)
        files = {k: v for k, v in modes.items() if (root / k).is_file() and k != ".dataset.lock"}
        dirs = {k: v for k, v in modes.items() if (root / k).is_dir()}
        assert files and dirs
        assert {k: oct(v) for k, v in files.items() if v != file_mode} == {}
        assert {k: oct(v) for k, v in dirs.items() if v != dir_mode} == {}
    assert stat.S_IMODE((out).stat().st_mode) == dir_mode


def test_card_names_each_non_empty_table_and_follows_commits(demo):
    text = demo.card_path.read_text()
    m = demo.manifest()
    assert text.startswith('---\nlicense: "unknown"\n')
    for name, e in m.tables.items():
        assert (f"- config_name: {name}\n" in text) == (e.rows > 0)
    assert f'path: "{m.tables["steps"].path}"' in text
    assert "| `steps` | 23 |" in text and "ye2020choreonet" in text
    save_revision(demo, "DEMO_W_1", 1, [StepSpec("NIL", 1), StepSpec("W-0-1", 6)], "alice")
    m2 = demo.manifest()
    text2 = demo.card_path.read_text()
    assert m2.tables["steps"].path != m.tables["steps"].path
    assert f'path: "{m2.tables["steps"].path}"' in text2 and "| `steps` | 25 |" in text2
    assert f"revision {m2.revision}\n" in text2


def test_text_below_the_mark_and_a_hand_written_readme_are_kept(demo):
    demo.card_path.write_text("# Our dances\n\nRecorded in Leeds.\n")
    demo.write_card()
    text = demo.card_path.read_text()
    assert text.startswith("---\n") and text.endswith(END_MARK + "\n\n# Our dances\n\nRecorded in Leeds.\n")
    demo.set_card(title="Leeds ballroom", license="CC-BY-4.0")
    text = demo.card_path.read_text()
    assert 'license: "CC-BY-4.0"' in text and "# Leeds ballroom" in text
    assert text.count("Recorded in Leeds.") == 1 and text.count(END_MARK) == 1
    assert Dataset.open(demo.root).manifest().license == "CC-BY-4.0"


def test_validate_writes_a_missing_card(demo):
    demo.card_path.unlink()
    r = subprocess.run([*CHOREO, "validate", str(demo.root), "--no-decode"], capture_output=True, text=True)
    assert r.returncode in (0, 1), r.stderr
    assert demo.card_path.read_text().startswith("---\nlicense:")


def test_validate_where_the_card_cannot_be_written_notes_and_still_validates(demo):
    # A directory where README.md should be stands for any folder the card cannot be written in
    # (a read-only checkout); root ignores permission bits, so they cannot be the test.
    demo.card_path.unlink()
    demo.card_path.mkdir()
    (demo.card_path / "x").write_text("x")
    r = subprocess.run(
        [*CHOREO, "validate", str(demo.root), "--no-decode", "--format", "json"], capture_output=True, text=True
    )
    assert r.returncode in (0, 1) and "note: the dataset card was not updated" in r.stderr and "README.md" in r.stderr
    assert isinstance(__import__("json").loads(r.stdout), list)


def test_duckdb_reads_every_table_with_the_manifest_counts(demo):
    m = demo.manifest()
    for name, e in m.tables.items():
        n = duckdb.sql(f"SELECT count(*) FROM '{demo.root / e.path}'").fetchall()[0][0]
        assert n == e.rows, name
    rows = duckdb.sql(
        f"SELECT cau, n_beats FROM '{demo.root / m.tables['steps'].path}' "
        "WHERE choreography_id = 'DEMO_W_1' ORDER BY position"
    ).fetchall()
    assert rows[:3] == [
        (c, n)
        for c, n in demo.read("steps")
        .query("choreography_id == 'DEMO_W_1'")[["cau", "n_beats"]]
        .head(3)
        .itertuples(index=False)
    ]


def test_hugging_face_datasets_loads_a_table_by_config(demo, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    import datasets

    d = datasets.load_dataset(str(demo.root), "steps")
    steps = d["train"]
    assert steps.num_rows == 23
    assert steps.column_names == ["choreography_id", "revision", "position", "cau", "start_beat", "n_beats"]
    assert steps[0]["choreography_id"] == "DEMO_W_1" and steps[0]["position"] == 0
    tracks = datasets.load_dataset(str(demo.root), "tracks")["train"]
    assert sorted(tracks["track_id"]) == sorted(demo.read("tracks")["track_id"])
    with pytest.raises(ValueError, match="features"):  # empty tables have no config
        datasets.load_dataset(str(demo.root), "features")
