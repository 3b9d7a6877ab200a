"""The Export page's "Download tables" zip, as the app builds it, is a dataset the validator accepts."""

import io
import sys
import zipfile
from pathlib import Path

from streamlit.testing.v1 import AppTest

from choreo.dataset.store import Dataset
from choreo.dataset.validate import validate

APP = str(Path(__file__).resolve().parents[2] / "annotator" / "app.py")


def test_prepared_tables_zip_with_media_validates_like_the_dataset(demo, monkeypatch, tmp_path):
    monkeypatch.setattr(sys, "argv", ["app.py", str(demo.root)])
    at = AppTest.from_file(APP, default_timeout=60)
    at.run()
    at.switch_page("screens/export.py").run()
    at.toggle(key="tables_media").set_value(True).run()
    at.button(key="prep_tables").click().run()
    assert not at.exception
    revision, data = at.session_state["dl_tables"]
    assert revision == demo.manifest().revision
    zipfile.ZipFile(io.BytesIO(data)).extractall(tmp_path / "got")
    got = Dataset.open(tmp_path / "got")
    assert [(f.code, f.key) for f in validate(got).findings] == [(f.code, f.key) for f in validate(demo).findings]
    assert validate(got).exit_code(strict=True) == 0
