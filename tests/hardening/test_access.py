"""choreo annotate on a non-loopback address: a warning, and the app only behind the access token."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest

import choreo.annotator.launch as launch_mod

GATE = str(Path(launch_mod.__file__).resolve().parent / "gate.py")


def _gate(ds_root, monkeypatch, token: str | None, query: str | None) -> AppTest:
    monkeypatch.setattr(sys, "argv", ["gate.py", str(ds_root)])
    if token is None:
        monkeypatch.delenv(launch_mod.TOKEN_ENV, raising=False)
    else:
        monkeypatch.setenv(launch_mod.TOKEN_ENV, token)
    at = AppTest.from_file(GATE, default_timeout=60)
    if query is not None:
        at.query_params["token"] = query
    return at.run()


@pytest.mark.parametrize(
    "token,query", [("s3cret-token", None), ("s3cret-token", "wrong"), (None, ""), ("s3cret-token", "s3cret-toke")]
)
def test_without_the_token_nothing_of_the_dataset_is_shown(demo, monkeypatch, token, query):
    at = _gate(demo.root, monkeypatch, token, query)
    assert not at.exception
    assert [e.value for e in at.error] and "needs an access token" in at.error[0].value
    assert not at.sidebar.text_input  # the app (its name box, its pages) did not run


def test_with_the_token_the_app_runs(demo, monkeypatch):
    at = _gate(demo.root, monkeypatch, "s3cret-token", "s3cret-token")
    assert not at.exception, [e.message for e in at.exception]
    assert not at.error
    assert at.sidebar.text_input(key="annotator") is not None


def test_launch_warns_and_turns_the_token_on_off_loopback(demo, monkeypatch, capsys):
    seen = {}

    def fake_run(cmd):
        seen["cmd"] = cmd
        seen["token"] = launch_mod.os.environ.get(launch_mod.TOKEN_ENV)
        return 0, None

    monkeypatch.setattr(launch_mod, "run_server", fake_run)
    monkeypatch.setattr(launch_mod, "_port_free", lambda a, p: True)
    monkeypatch.delenv(launch_mod.TOKEN_ENV, raising=False)
    assert launch_mod.launch(demo.root, address="0.0.0.0", headless=True) == 0
    err = capsys.readouterr().err
    assert "WARNING: 0.0.0.0 is reachable from the network" in err
    assert seen["cmd"][4].endswith("gate.py") and len(seen["token"]) >= 16
    assert f"?token={seen['token']}" in err
    monkeypatch.setenv(launch_mod.TOKEN_ENV, "chosen-token")
    launch_mod.launch(demo.root, address="192.168.1.5", headless=True)
    assert seen["token"] == "chosen-token" and "the one set in CHOREO_ANNOTATOR_TOKEN" in capsys.readouterr().err
    for loop in ("127.0.0.1", "localhost", "::1"):
        launch_mod.launch(demo.root, address=loop, headless=True)
        assert seen["cmd"][4].endswith("app.py")
        assert "WARNING" not in capsys.readouterr().err
