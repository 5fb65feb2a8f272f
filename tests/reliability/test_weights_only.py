"""Checkpoints and weights load with ``torch.load(..., weights_only=True)``: a file that would run
code when unpickled is refused with its name, and the code does not run."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
#: Folders whose code loads files a user gives (checkpoints, --weights).
SOURCE_DIRS = ("sfmbench", "baselines", "metrics", "benchmarks")

RAN: list[str] = []


def _mark(what: str) -> None:
    RAN.append(what)


class _Payload:
    """Unpickling this calls ``_mark`` (what a malicious checkpoint would do with os.system)."""

    def __reduce__(self):
        return _mark, ("unpickled code ran",)


def _torch_load_calls(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "load" \
                and isinstance(node.func.value, ast.Name) and node.func.value.id == "torch":
            yield node


def test_every_torch_load_passes_weights_only_true():
    calls = []
    for folder in SOURCE_DIRS:
        for path in sorted((REPO / folder).rglob("*.py")):
            for node in _torch_load_calls(path):
                kw = {k.arg: k.value for k in node.keywords}
                ok = isinstance(kw.get("weights_only"), ast.Constant) and kw["weights_only"].value is True
                calls.append((f"{path.relative_to(REPO)}:{node.lineno}", ok))
    assert calls, "no torch.load call found: the scan looks in the wrong place"
    assert [where for where, ok in calls if not ok] == []


def test_a_checkpoint_that_would_run_code_is_refused_and_the_code_does_not_run(tmp_path):
    torch = pytest.importorskip("torch")
    from sfmbench.errors import InputError
    from sfmbench.models.sfmnet.train import read_checkpoint

    path = tmp_path / "evil.pt"
    torch.save({"format": "x", "model": _Payload()}, path)
    RAN.clear()
    with pytest.raises(InputError, match=rf"{path}: not a readable SfM-Net checkpoint"):
        read_checkpoint(path)
    assert RAN == []
    torch.load(path, weights_only=False)   # the same file unpickled without the guard runs the code
    assert RAN == ["unpickled code ran"]
