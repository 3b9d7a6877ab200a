"""New dances from exchange files: ``import-steps DS --new --track TRACK --dance-type T FILE`` creates a draft of the
importing person, through the same checks as an import into a dance that exists."""

from __future__ import annotations

import json

import pytest
from inprocess import run_cli
from test_exchange import WALTZ_STEPS

from choreo.dataset.choreography import history
from choreo.dataset.exchange.apply import dance_on_grid
from choreo.dataset.store import Dataset


@pytest.mark.parametrize("suffix", [".txt", ".csv", ".svl", ".eaf"])
def test_a_file_made_in_another_tool_becomes_a_new_draft_dance(demo, tmp_path, suffix):
    out = tmp_path / f"steps{suffix}"
    assert run_cli("export-steps", demo.root, "DEMO_W_1", "-o", out).returncode == 0
    r = run_cli(
        "import-steps", demo.root, "--new", "--track", "demo-waltz", "--dance-type", "W", "--name", "Ana's waltz",
        out, "--annotator", "Ana Ruiz",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    cid = "DANCE_W_demo-waltz_Ana-Ruiz"
    assert r.stdout.startswith(f"{cid}: a new draft dance 'Ana's waltz' of demo-waltz by Ana Ruiz, 12 steps (42 beats)")
    h = history(demo, cid)
    assert h[["revision", "annotator", "status", "name"]].values.tolist() == [[1, "Ana Ruiz", "draft", "Ana's waltz"]]
    assert h["comment"].iloc[0] == f"imported from {out}"
    d = dance_on_grid(demo, cid)
    assert [(s.cau, s.n_beats) for s in d.specs] == WALTZ_STEPS and d.offset_beat == 0


def test_a_new_dance_starts_on_the_beat_of_its_first_step(demo, tmp_path):
    f = tmp_path / "late.txt"
    f.write_text("4.5\t6.5\tW-1-1\n6.5\t8.5\tW-2-1\n")  # the demo waltz's beats are 0.5 + k * 2/3 s: beat 6 is 4.5 s
    r = run_cli(
        "import-steps", demo.root, "--new", "--track", "demo-waltz", "--dance-type", "W", f, "--annotator", "Bo"
    )
    assert r.returncode == 0, r.stderr
    d = dance_on_grid(demo, "DANCE_W_demo-waltz_Bo")
    assert d.offset_beat == 6 and [(s.cau, s.n_beats) for s in d.specs] == [("W-1-1", 3), ("W-2-1", 3)]


@pytest.mark.parametrize(
    "args, content, says",
    [
        (["--track", "demo-waltz", "--dance-type", "W"], "0.5\t2.5\tX-1-1\n", r"not in the CAU library .* 'X-1-1'"),
        (["--track", "demo-waltz", "--dance-type", "C"], "0.5\t2.5\tW-0-1\n", "is of dance type W, not 'C'"),
        (["--track", "nope", "--dance-type", "W"], "0.5\t2.5\tW-0-1\n", "no track 'nope'"),
        (["--track", "demo-waltz", "--dance-type", "W"], "0.5\t1e9\tW-0-1\n", "is after the audio ends"),
        (["--track", "demo-waltz"], "0.5\t2.5\tW-0-1\n", "--new needs --track TRACK and --dance-type T"),
        (["--track", "demo-waltz", "--dance-type", "W", "--name", "DEMO_C_1"], "0.5\t2.5\tW-0-1\n", "DEMO_C_1"),
    ],
)
def test_a_new_dance_from_a_bad_file_is_refused_and_nothing_is_stored(demo, tmp_path, args, content, says):
    f = tmp_path / "steps.txt"
    f.write_text(content)
    rev = demo.manifest().revision
    r = run_cli("import-steps", demo.root, "--new", *args, f, "--annotator", "Ana")
    assert r.returncode == 2, r.stdout + r.stderr
    assert __import__("re").search(says, r.stderr), r.stderr
    assert Dataset.open(demo.root).manifest().revision == rev


def test_new_dance_flags_without_new_and_a_second_file_are_refused(demo, tmp_path):
    f = tmp_path / "steps.txt"
    f.write_text("0.5\t2.5\tW-0-1\n")
    r = run_cli("import-steps", demo.root, "DEMO_W_1", f, "--track", "demo-waltz", "--annotator", "Ana")
    assert r.returncode == 2 and "give them with --new" in r.stderr
    r = run_cli("import-steps", demo.root, "--new", "DEMO_W_1", f, "--track", "demo-waltz", "--dance-type", "W")
    assert r.returncode == 2 and "with --new give the dataset and the file only" in r.stderr


def test_label_studio_tasks_made_outside_become_new_dances(demo, tmp_path):
    run_cli("export-labelstudio", demo.root, "-o", tmp_path / "ls", "--dances", "DEMO_W_1")
    result = json.loads((tmp_path / "ls" / "tasks.json").read_text())[0]["predictions"][0]["result"]
    task = {"id": 40, "data": {"audio": "/data/upload/1/song.wav"}}  # a project of their own: audio only
    task["annotations"] = [{"id": 41, "completed_by": {"first_name": "Bo", "last_name": "Chen"}, "result": result}]
    f = tmp_path / "outside.json"
    f.write_text(json.dumps([task]))
    r = run_cli("import-labelstudio", demo.root, f)
    assert r.returncode == 2 and "task 40 has no data.choreography_id" in r.stderr and "--new --track" in r.stderr
    args = ("import-labelstudio", demo.root, f, "--new", "--track", "demo-waltz", "--dance-type", "W")
    r = run_cli(*args)
    assert r.returncode == 0, r.stderr
    assert "DANCE_W_demo-waltz_Bo-Chen: revision 1 by Bo Chen" in r.stdout
    assert [(s.cau, s.n_beats) for s in dance_on_grid(demo, "DANCE_W_demo-waltz_Bo-Chen").specs] == WALTZ_STEPS
    r = run_cli(*args)  # safe to re-run
    assert r.returncode == 0 and "0 annotations imported, 1 already imported" in r.stdout
