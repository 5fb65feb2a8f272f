"""The manifest's git state: a run's own output folder inside the tree does not make it dirty."""
from __future__ import annotations

import shutil
import subprocess

import pytest

from sfmbench.report.manifest import git_state


@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_the_runs_output_folder_is_not_a_change_of_the_source_tree(tmp_path):
    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports" / "table.md").write_text("old\n")
    git("add", ".")
    git("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-q", "-m", "init")
    assert git_state(tmp_path)["dirty"] is False
    (tmp_path / "reports" / "table.md").write_text("new\n")        # the run rewrites its tables
    assert git_state(tmp_path)["dirty"] is True
    assert git_state(tmp_path, output=tmp_path / "reports")["dirty"] is False
    assert git_state(tmp_path, output=tmp_path / "elsewhere")["dirty"] is True
    (tmp_path / "code.py").write_text("x = 2\n")                    # the code changed: dirty whatever the output
    assert git_state(tmp_path, output=tmp_path / "reports")["dirty"] is True
