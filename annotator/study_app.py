"""The rating page of a study: ``choreo study serve STUDY`` runs it (its own Streamlit app, beside the annotator).

As a module it holds :func:`serve`; run by Streamlit (``streamlit run study_app.py -- STUDY``) it
shows the page of :mod:`choreo.annotator.screens.study`. The server is started and stopped as the
annotator's is (:mod:`choreo.annotator.launch`: signals passed on, no server outliving its command).
"""

from __future__ import annotations

import hmac
import os
import secrets
import signal
import sys
from pathlib import Path

APP = Path(__file__).resolve()
TOKEN_ENV = "CHOREO_STUDY_TOKEN"  # the access token when the page is served on an address other than loopback
EXIT_INTERNAL, EXIT_INTERRUPTED = 4, 130


def serve(folder: Path, port: int = 8502, address: str = "127.0.0.1", headless: bool = False) -> int:
    """Serve the rating page of the study in ``folder`` until it stops (exit codes as ``choreo annotate``'s)."""
    from choreo.annotator.launch import _loopback, _port_free, run_server, streamlit_command
    from choreo.baselines.study.io import read_study
    from choreo.dataset.store import DatasetError

    study = read_study(Path(folder))  # a study without its videos is refused here, not on a rater's screen
    if not _port_free(address, port):
        raise DatasetError(f"port {port} on {address} is in use (another server?); stop it or pass --port")
    url = f"http://{address}:{port}"
    if not _loopback(address):  # reachable from the network: a token guards the page, as the annotator's does
        token = os.environ.get(TOKEN_ENV) or secrets.token_urlsafe(16)
        os.environ[TOKEN_ENV] = token  # the server inherits it
        url = f"{url}/?token={token}"
        print(
            f"study: WARNING: {address} is reachable from the network: anyone who has the address with its token can "
            f"add ratings to {folder}; give raters this address: {url}",
            file=sys.stderr,
        )
    print(f"study {study.name} on {url}: {len(study.trials)} trials", file=sys.stderr)
    cmd = streamlit_command(APP, [str(Path(folder).resolve())], port, address, headless, client_toolbarMode="minimal")
    rc, signum = run_server(cmd)
    if signum is not None:
        print(f"study: stopped on {signal.Signals(signum).name}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if rc != 0:
        print(f"study: the page's server exited with status {rc}", file=sys.stderr)
        return EXIT_INTERNAL
    return 0


if __name__ == "__main__":  # run by Streamlit
    import streamlit as st

    st.set_page_config(page_title="choreo study", layout="wide")
    token = os.environ.get(TOKEN_ENV, "")
    if token and not st.session_state.get("_study_access"):
        given = st.query_params.get("token", "")
        if not hmac.compare_digest(given.encode(), token.encode()):  # the time taken tells nothing of a guess
            st.error("This study needs its access token: open the address the study's organiser gave you.")
            st.stop()
        st.session_state["_study_access"] = True
    st.navigation([st.Page("screens/study.py", title="Study", url_path="study", default=True)], position="hidden").run()
