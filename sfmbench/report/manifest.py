"""``manifest.json``: what produced a suite's tables (versions, commit, hashes, seeds, timings, data)."""
from __future__ import annotations

import importlib.metadata as md
import platform
import subprocess
from pathlib import Path
from typing import Any

#: Distributions whose versions decide numbers.
PACKAGES = ("sfmbench", "numpy", "scipy", "pandas", "torch", "opencv-contrib-python-headless", "pycolmap",
            "evo", "matplotlib", "pillow")


def to_plain(obj: Any) -> Any:
    from ..runner.cache import to_plain as plain

    return plain(obj)


def package_versions(extra: tuple[str, ...] = ()) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in (*PACKAGES, *extra):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


def git_state(path: Path | None = None, output: str | Path | None = None) -> dict[str, Any]:
    """Commit of the source tree sfmbench runs from, and whether it has uncommitted changes; the
    run's own ``output`` folder does not count where it lies inside the tree (``--out reports``
    rewrites tracked tables while it runs)."""
    here = path or Path(__file__).resolve().parents[2]

    def git(*args: str) -> str | None:
        try:
            res = subprocess.run(["git", "-C", str(here), *args], capture_output=True, text=True, timeout=10, check=False)
        except (OSError, subprocess.SubprocessError):
            return None
        return res.stdout.strip() if res.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None}
    exclude = []
    if output is not None:
        top = git("rev-parse", "--show-toplevel")
        try:
            rel = Path(output).resolve().relative_to(Path(top).resolve()) if top else None
        except ValueError:
            rel = None
        if rel is not None and rel.parts:
            exclude = ["--", ".", f":(exclude){rel.as_posix()}"]
    status = git("status", "--porcelain", "--untracked-files=no", *exclude)
    return {"commit": commit, "dirty": bool(status)}


def _threads(run=None) -> dict[str, Any]:
    """CPU threads in effect (torch CPU results can depend on them): this process's, and how the
    units ran (``jobs``: 1 here, N worker processes, or None on a cluster; ``scheduler``;
    ``threads_per_worker``: the torch, OpenCV and BLAS threads of each worker's units)."""
    import os
    import sys

    torch = sys.modules.get("torch")
    out = {"OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"), "cpu_count": os.cpu_count(),
           "torch_threads": torch.get_num_threads() if torch is not None else None}
    execution = dict(getattr(run, "execution", None) or {"jobs": 1})
    if execution.get("jobs") == 1 and "threads_per_worker" not in execution:
        execution["threads_per_worker"] = out["torch_threads"]   # the units ran in this process
    return {**out, **execution}


def _git(run) -> dict[str, Any]:
    """The tree's state when the run started and when its files were written; if they differ,
    the rows' ``code`` hashes (taken when each model was imported) say which code ran."""
    now = git_state(output=getattr(run, "out_dir", None))
    start = getattr(run, "git_at_start", None) or now
    out = {"commit": start.get("commit"), "dirty": start.get("dirty"),
           "commit_at_write": now.get("commit"), "dirty_at_write": now.get("dirty")}
    if start != now:
        out["note"] = ("the source tree changed during the run; each row's code.source hash identifies "
                       "the code its model ran (cached entries are keyed by it)")
    return out


def build_manifest(run) -> dict[str, Any]:
    """The manifest of a :class:`~sfmbench.runner.run.SuiteRun`."""
    rows = []
    for row in run.rows:
        rows.append({
            "row": row.spec.label, "model": row.spec.model, "variant": row.spec.variant,
            "config": to_plain(row.spec.config), "status": row.status, "error": row.error,
            "config_hash": row.config_hash, "code": row.code, "fit_s": row.fit_s, "checkpoint": row.checkpoint,
            "supervision": sorted(s.value for s in row.spec.supervision), "scale_protocol": row.spec.scale.value,
            # torch's thread count where it is part of the row's cache key (it changes the predictions)
            "torch_threads": getattr(row, "threads", None),
            "frames_expected": getattr(row, "frames_expected", None),
            "frames_failed": getattr(row, "frames_failed", None),
            "entries": [{"dataset": e.fmt, "sequence": e.sequence.name, "key": e.key, "cached": e.cached,
                         "predict_s": e.timing_s, "error": e.error,
                         "error_kind": e.kind.value if getattr(e, "kind", None) else None} for e in row.entries],
        })
    return {
        "suite": run.suite.name,
        "profile": run.profile.name,
        "seed": run.seed,
        "device": run.device,
        "python": platform.python_version(),
        "threads": _threads(run),
        "platform": platform.platform(),
        "packages": package_versions(),
        "git": _git(run),
        "data": {fmt: {"kind": src.kind, "origin": src.origin, "root": str(src.root),
                       "fingerprint": run.fingerprints.get(fmt),
                       "options": to_plain(getattr(run, "data_options", {}).get(fmt, {}))}
                 for fmt, src in run.sources.items()},
        "datasets_not_run": {fmt: why for fmt, why in getattr(run, "skipped_datasets", [])},
        "test_sequences": {fmt: [s.name for s in seqs] for fmt, seqs in run.test_sets.items()},
        "rows": rows,
        "timings_s": dict(run.timings),
    }
