"""The Python API's page (docs/python_api.md): its example runs and prints what the page shows,
and the API raises the errors the command line prints."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import workbench
from workbench.studies.load import StudyError
from workbench.workflows.progress import WorkflowError

ROOT = Path(__file__).resolve().parents[1]
PAGE = (ROOT / "docs" / "python_api.md").read_text()


def test_the_pages_example_prints_what_the_page_shows(tmp_path):
    code = re.findall(r"```python\n(.*?)```", PAGE, flags=re.S)[0]
    shown = re.findall(r"```text\n(.*?)```", PAGE, flags=re.S)[0]
    (tmp_path / "studies").mkdir()
    shutil.copy(ROOT / "studies" / "smoke.yaml", tmp_path / "studies")
    (tmp_path / "example.py").write_text(code)
    for _ in range(2):  # the second call resumes from the stored runs
        done = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True,
                              text=True, timeout=600)  # fmt: skip
        assert done.returncode == 0, done.stderr
        assert done.stdout == shown


def test_the_api_raises_what_the_command_line_prints(tmp_path):
    with pytest.raises(StudyError, match="file not found"):
        workbench.run(tmp_path / "missing.yaml")
    with pytest.raises(WorkflowError, match="executor 'threads'"):
        workbench.run(ROOT / "studies" / "smoke.yaml", executor="threads")
