"""The generator's ``tiny`` scenes for the catalogue of malformed inputs, written once a session."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    from sfmbench.data.synth import write_all

    root = tmp_path_factory.mktemp("tiny-scenes")
    write_all(root, preset="tiny")
    return root


@pytest.fixture(autouse=True)
def _scene_cache(tmp_path_factory, monkeypatch):
    """Built-in scenes a command may generate go to a session folder, never ~/.cache."""
    monkeypatch.setenv("SFMBENCH_CACHE", str(tmp_path_factory.getbasetemp() / "synth-cache"))
