"""What invalidates a method's cached predictions: its code, wherever in its package it lives."""
from __future__ import annotations

import importlib
import sys

from sfmbench.runner import cache


def test_an_edit_to_a_helper_in_another_folder_of_the_package_changes_the_code_version(tmp_path, monkeypatch):
    # before, only the folder of the module defining the class was hashed: a plugin's constant
    # in mypl/helpers/ could change and its cached predictions were served as before
    pkg = tmp_path / "site" / "mypl_cachetest"
    (pkg / "helpers").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "helpers" / "__init__.py").write_text("")
    (pkg / "helpers" / "depthconst.py").write_text("VALUE = 10.0\n")
    (pkg / "method.py").write_text("from .helpers.depthconst import VALUE\n\n\nclass M:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    monkeypatch.setattr(cache, "_SOURCE_HASHES", {})
    try:
        cls = importlib.import_module("mypl_cachetest.method").M
        first = cache.code_version(cls)
        assert first["class"] == "mypl_cachetest.method.M" and "package" in first
        (pkg / "helpers" / "depthconst.py").write_text("VALUE = 0.5\n")
        assert cache.code_version(cls) == first  # pinned for the process: the code in memory is the old one
        monkeypatch.setattr(cache, "_SOURCE_HASHES", {})  # a new process
        second = cache.code_version(cls)
        assert second["source"] == first["source"]  # method.py's folder did not change
        assert second["package"] != first["package"]
    finally:
        for name in [m for m in sys.modules if m.startswith("mypl_cachetest")]:
            sys.modules.pop(name)


def test_a_single_file_module_has_no_package_hash(tmp_path, monkeypatch):
    (tmp_path / "onefile_cachetest.py").write_text("class M:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(cache, "_SOURCE_HASHES", {})
    try:
        version = cache.code_version(importlib.import_module("onefile_cachetest").M)
        assert "source" in version and "package" not in version
    finally:
        sys.modules.pop("onefile_cachetest", None)


def test_the_entry_key_names_the_frames_not_only_their_count():
    # another split of one drive can pick as many frames, not the same ones
    import numpy as np

    from sfmbench.runner.run import _frame_names_hash
    from sfmbench.types import Frame, Intrinsics, LazyFrames, Sequence

    def seq(frames):
        return Sequence("drive", Intrinsics(5.0, 5.0, 2.5, 1.5, 6, 4), frames)

    def frame(name):
        return Frame(image=np.zeros((4, 6, 3), np.uint8), name=name)

    def never():
        raise AssertionError("a frame was decoded to name it")

    a = _frame_names_hash(seq([frame("0000000001"), frame("0000000002")]))
    b = _frame_names_hash(seq([frame("0000000001"), frame("0000000003")]))
    assert a != b and a == _frame_names_hash(seq([frame("0000000001"), frame("0000000002")]))
    assert _frame_names_hash(seq(LazyFrames([never, never], ["0000000001", "0000000002"]))) == a
    assert _frame_names_hash(seq(LazyFrames([never, never]))) is None
