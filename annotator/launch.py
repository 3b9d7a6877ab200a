"""Start the Streamlit app on a dataset (the built-in demo dataset when none is given).

The command owns its server: SIGTERM, SIGINT and SIGHUP sent to ``choreo annotate``
(by a service manager, a script, a test fixture or Ctrl-C) are passed on to the
Streamlit child, the command waits for it to exit and then exits 130 (interrupted).
On Linux the child is also asked to stop when the command itself dies without a
chance to forward anything (SIGKILL), so no server outlives its command.
"""

from __future__ import annotations

import ctypes
import errno
import ipaddress
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

from choreo.dataset.accounts import has_accounts
from choreo.dataset.demo import ensure_demo
from choreo.dataset.store import Dataset, DatasetError

APP = Path(__file__).resolve().parent / "app.py"
TOKEN_ENV = "CHOREO_ANNOTATOR_TOKEN"  # the access token when the address is not loopback (see annotator/gate.py)

FORWARDED = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
STOP_GRACE_S = 10.0  # Streamlit stops in well under a second; past this it is killed
EXIT_INTERNAL, EXIT_INTERRUPTED = 4, 130
_PR_SET_PDEATHSIG = 1


def _port_free(address: str, port: int) -> bool:
    family = socket.AF_INET6 if ":" in address else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as Tornado binds: TIME_WAIT is no obstacle
        try:
            s.bind((address, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return False
            raise DatasetError(f"cannot listen on {address}:{port}: {exc.strerror}") from exc
    return True


_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


def _stop_with_parent() -> None:  # runs in the child between fork and exec: nothing that allocates much
    if _LIBC is not None:
        _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def run_server(cmd: list[str]) -> tuple[int, int | None]:
    """Run ``cmd`` until it exits, passing on SIGTERM, SIGINT and SIGHUP.

    Returns the child's exit status and the first signal received (None if none).
    A child still running :data:`STOP_GRACE_S` after a forwarded signal is killed.
    """
    received: list[int] = []
    proc = subprocess.Popen(cmd, preexec_fn=_stop_with_parent if _LIBC is not None else None)

    def forward(signum: int, _frame) -> None:
        received.append(signum)
        # Streamlit stops cleanly on SIGTERM or SIGINT but dies outright on SIGHUP.
        try:
            proc.send_signal(signal.SIGINT if signum == signal.SIGINT else signal.SIGTERM)
        except ProcessLookupError:
            pass

    previous = {s: signal.signal(s, forward) for s in FORWARDED}
    try:
        while True:
            try:
                rc = proc.wait(STOP_GRACE_S if received else None)
                break
            except subprocess.TimeoutExpired:
                proc.kill()
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    return rc, (received[0] if received else None)


def _loopback(address: str) -> bool:
    if address == "localhost":
        return True
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:  # a host name: it may resolve to any interface
        return False


def streamlit_command(
    app: Path | str, app_args: list[str], port: int, address: str = "127.0.0.1", headless: bool = True, **options: str
) -> list[str]:
    """``python -m streamlit run APP -- APP_ARGS`` with the settings every server of this app uses (no usage
    statistics, no e-mail prompt, no welcome message); ``options`` adds Streamlit settings,
    ``server_fileWatcherType="none"`` for ``--server.fileWatcherType none``."""
    cmd = [sys.executable, "-m", "streamlit", "run", str(app), "--server.address", address, "--server.port", str(port)]
    cmd += ["--server.headless", "true" if headless else "false", "--browser.gatherUsageStats", "false"]
    # Streamlit's own welcome lines ("You can now view your Streamlit app...", its URLs, an advert) on stdout would
    # mix with this command's output; the command says its address itself, on stderr
    cmd += ["--server.showEmailPrompt", "false", "--logger.hideWelcomeMessage", "true"]
    for key, value in options.items():
        cmd += ["--" + key.replace("_", ".", 1), value]
    return cmd + ["--", *app_args]


def _demo_features(ds: Dataset) -> None:
    """The built-in demo ships exact beat grids but no madmom features (the data part builds it without madmom): the
    annotator computes them once (a few seconds), so its figure shows the activations and chroma from the start."""
    from choreo.dataset.music.pipeline import run_features, tracks_without_features

    missing = tracks_without_features(ds)
    if not missing:
        return
    print(f"annotator: extracting the demo's music features ({len(missing)} tracks, once)", file=sys.stderr)
    try:
        summary = run_features(ds, missing, workers=1)
    except (ImportError, DatasetError) as exc:  # the app still works: the Tracks page says how to get them
        print(f"annotator: the demo's features were not computed: {exc}", file=sys.stderr)
        return
    if summary.failed:
        print(f"annotator: features failed for {[r.track_id for r in summary.failed]}", file=sys.stderr)


def launch(ds_path: Path | None, port: int = 8501, address: str = "127.0.0.1", headless: bool = False) -> int:
    """Serve the app until it stops: 0 when it exits cleanly by itself, 130 when stopped by a
    signal, 4 when the server failed (its own message is above)."""
    ds = Dataset.open(ds_path) if ds_path else ensure_demo()
    if not ds_path:
        _demo_features(ds)
    if not _port_free(address, port):
        raise DatasetError(f"port {port} on {address} is in use (another annotator or server?); stop it or pass --port")
    app, url = APP, f"http://{address}:{port}"
    if not _loopback(address) and has_accounts(ds):  # every page asks for a sign-in first (annotator/views/signin.py)
        app = APP.parent / "gate.py"  # which lets a dataset with accounts through to its sign-in
        print(
            f"annotator: {address} is reachable from the network; {ds.root} has accounts, so each person signs in "
            "with their own ('choreo users list' shows them).",
            file=sys.stderr,
        )
    elif not _loopback(address):  # reachable from the network: a token guards the app
        import secrets

        chosen = os.environ.get(TOKEN_ENV, "")
        token = chosen or secrets.token_urlsafe(16)
        os.environ[TOKEN_ENV] = token  # the server inherits it
        app, url = APP.parent / "gate.py", f"{url}/?token={token}"
        print(
            f"annotator: WARNING: {address} is reachable from the network: anyone who can reach it and has the token "
            "can edit "
            "this dataset. The token is "
            f"{'the one set in ' + TOKEN_ENV if chosen else 'new, set ' + TOKEN_ENV + ' to choose it'}.",
            file=sys.stderr,
        )
    print(f"annotator on {url} for dataset {ds.root}", file=sys.stderr)
    cmd = streamlit_command(app, [str(ds.root)], port, address, headless, client_toolbarMode="minimal")
    rc, signum = run_server(cmd)
    if signum is not None:
        print(f"annotator: stopped on {signal.Signals(signum).name}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if rc != 0:
        print(f"annotator: the app server exited with status {rc}", file=sys.stderr)
        return EXIT_INTERNAL
    return 0
