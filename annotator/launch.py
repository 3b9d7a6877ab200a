"""Start the Streamlit app on a dataset (the built-in demo dataset when none is given)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from dataset.demo import ensure_demo
from dataset.store import Dataset

APP = Path(__file__).resolve().parent / "app.py"


def launch(ds_path: Path | None, port: int = 8501, address: str = "127.0.0.1", headless: bool = False) -> int:
    ds = Dataset.open(ds_path) if ds_path else ensure_demo()
    print(f"annotator on http://{address}:{port} for dataset {ds.root}", file=sys.stderr)
    cmd = [
        sys.executable, "-m", "streamlit", "run", str(APP),
        "--server.address", address, "--server.port", str(port),
        "--server.headless", "true" if headless else "false",
        "--browser.gatherUsageStats", "false", "--client.toolbarMode", "minimal",
        "--", str(ds.root),
    ]
    try:
        return subprocess.call(cmd)
    except KeyboardInterrupt:
        return 130
