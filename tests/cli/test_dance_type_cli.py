"""choreo dance-type add/list and choreo track-add --type with declared types: exit codes and messages."""

from __future__ import annotations

import json

from inprocess import run_cli

from choreo.cli import EXIT_INPUT, EXIT_OK
from choreo.dataset.store import Dataset


def run(*args):
    p = run_cli(*args)
    assert "Traceback" not in p.stderr
    return p


def test_declare_list_and_add_a_track(tmp_path):
    ds = tmp_path / "d"
    assert run("demo", ds).returncode == EXIT_OK
    audio = Dataset.open(ds).resolve(Dataset.open(ds).read("tracks")["path"].iloc[0])

    p = run("track-add", ds, audio, "--type", "gBR")
    assert p.returncode == EXIT_INPUT
    assert (
        "unknown dance type 'gBR'" in p.stderr
        and f"choreo dance-type add {ds} gBR --name NAME --beats-per-bar N --tempo MIN:MAX" in p.stderr
    )

    p = run("dance-type", "add", ds, "gBR", "--name", "Break", "--beats-per-bar", "4", "--tempo", "80:130")
    assert p.returncode == EXIT_OK, p.stderr
    assert p.stdout.startswith("declared dance type gBR (Break): 4 beats per bar, 80 to 130 bpm")

    p = run("dance-type", "list", ds, "--format", "json")
    rows = {r["code"]: r for r in json.loads(p.stdout)}
    assert list(rows) == ["C", "R", "T", "W", "gBR"]
    assert rows["gBR"] == {
        "code": "gBR",
        "name": "Break",
        "beats_per_bar": 4,
        "min_bpm": 80.0,
        "max_bpm": 130.0,
        "source": "declared",
    }
    assert rows["W"]["beats_per_bar"] == 3 and rows["W"]["source"] == "release"

    p = run("track-add", ds, audio, "--type", "gBR", "--title", "a break")
    assert p.returncode == EXIT_OK, p.stderr
    tracks = Dataset.open(ds).read("tracks")
    assert (tracks["dance_type"] == "gBR").sum() == 1
    assert run("validate", ds).returncode == EXIT_OK


def test_bad_declarations_exit_2_with_the_reason(tmp_path):
    ds = tmp_path / "d"
    assert run("demo", ds).returncode == EXIT_OK
    before = (ds / "dataset.json").read_bytes()
    for args, says in [
        (["W", "--name", "Waltz", "--beats-per-bar", "3", "--tempo", "60:100"], "a dance type of the release (Waltz)"),
        (
            ["gBR", "--name", "Break", "--beats-per-bar", "4", "--tempo", "130:80"],
            "min_bpm 130 is not below max_bpm 80",
        ),
        (["gBR", "--name", "Break", "--beats-per-bar", "4", "--tempo", "fast"], "--tempo expects MIN:MAX in bpm"),
        (
            ["gBR", "--name", "Break", "--beats-per-bar", "40", "--tempo", "80:130"],
            "beats_per_bar is not usable: 40 is greater than the maximum of 16",
        ),
        (["hip-hop", "--name", "Hip-hop", "--beats-per-bar", "4", "--tempo", "80:130"], "code is not usable"),
        (["gBR", "--name", "Break", "--beats-per-bar", "4", "--tempo", "nan:inf"], "is not two finite numbers"),
        (["gBR", "--name", "Break", "--beats-per-bar", "4", "--tempo", "80:inf"], "is not two finite numbers"),
        (["gBR", "--name", "Break", "--beats-per-bar", "1", "--tempo", "80:130"], "1 is less than the minimum of 2"),
    ]:
        p = run("dance-type", "add", ds, *args)
        assert p.returncode == EXIT_INPUT and says in p.stderr, (args, p.stderr)
    assert (ds / "dataset.json").read_bytes() == before
    assert (
        run("dance-type", "add", ds, "gBR", "--name", "Break", "--beats-per-bar", "4", "--tempo", "80:130").returncode
        == EXIT_OK
    )
    p = run("dance-type", "add", ds, "gBR", "--name", "Breaking", "--beats-per-bar", "4", "--tempo", "90:140")
    assert p.returncode == EXIT_INPUT and "declares 'gBR' a second time" in p.stderr
