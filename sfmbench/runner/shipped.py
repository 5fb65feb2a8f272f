"""Weights shipped in the package: which fit a checkpoint stands for, and whether it applies.

A shipped checkpoint is ``sfmbench/weights/<name>.pt`` (a checkpoint of ``sfmbench train``'s
format, the optimizer state dropped, floating tensors in half precision where the scores allow)
or ``<name>.npz`` (a floor's fit, :mod:`sfmbench.baselines.floors`) with its manifest
``<name>.json`` (:data:`MANIFEST_FORMAT`; ``file`` names the checkpoint):

* ``row``, ``model``, ``suites``, ``row_config``: the table row (``model:variant``), the suites it
  serves and the row's configuration (what the runner builds the model with);
* ``method_config``: the method's ``config()`` it was trained with, ``seed`` the run's seed;
* ``fit``: what it was fitted on: the scope and, per dataset, the built-in scenes' identity
  (format, generator preset, data seed, generator version), split, loader options and, for a fit
  on one test sequence, its name;
* ``key``: :func:`fit_key` of those, which the runner computes for a row to find its weights;
* ``command``, ``steps``, ``threads``, ``precision``, ``data_fingerprint`` (a hash of the
  training data's files), ``scores`` (the row's figures measured right after training, full
  precision) and ``probe`` (the prediction on one frame of the analytic toy street, which a test
  compares at 1e-4: :func:`probe_values`).

A row uses shipped weights only when its configuration and seed are those of the manifest and its
data are the built-in scenes; otherwise it trains and :func:`why_not` says why.
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..io.hashing import file_sha256
from .cache import stable_hash, to_plain

MANIFEST_FORMAT = "sfmbench.shipped/1"
#: where the package keeps its weights
WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"
#: the toy street of the probe: frames, size and seed (sfmbench.models.sfmnet.toy_scene)
PROBE_STREET = (3, 96, 320, 7)
#: pixels (row, column) of the probe frame's depth kept in the manifest
PROBE_PIXELS = ((10, 20), (48, 160), (80, 300), (90, 40))
PROBE_TOLERANCE = 1e-4


@dataclass(frozen=True)
class Shipped:
    """One shipped checkpoint: its ``.pt`` path and its manifest."""

    path: Path
    manifest: Mapping[str, Any]

    @property
    def origin(self) -> str:
        """What the table says of the row's weights."""
        m = self.manifest
        if m.get("steps"):
            return f"shipped weights ({self.path.name}: {m['steps']} steps, {m['command']})"
        return f"shipped fit ({self.path.name}: {m['command']})"


def fit_key(model: str, method_config: Mapping[str, Any], seed: int, fit: Mapping[str, Any]) -> str:
    """The identity of a fit: the model, its configuration (``Method.config()`` without a
    checkpoint), the run's seed and what it was fitted on (:func:`fit_data`)."""
    config = {k: v for k, v in dict(method_config).items() if k != "checkpoint_sha256"}
    return stable_hash({"model": model, "config": config, "seed": int(seed), "fit": fit}, 24)


def builtin_identity(fmt: str, preset: str) -> dict[str, Any]:
    """What identifies the built-in ``fmt`` dataset without generating it."""
    from ..data.synth import GENERATOR_VERSION
    from .data import DATA_SEED

    return {"fmt": fmt, "preset": preset, "data_seed": DATA_SEED, "generator_version": GENERATOR_VERSION}


def fit_data(scope: str, datasets: list[dict[str, Any]], sequence: str | None = None) -> dict[str, Any]:
    """The ``fit`` part of a key: the fit's scope, each dataset's :func:`builtin_identity` with
    its split and loader options, and the sequence of a per-sequence fit."""
    return to_plain({"scope": scope, "datasets": datasets, "sequence": sequence})


def load_index(folder: Path | None = None) -> list[Shipped]:
    """Every shipped checkpoint in ``folder`` (default :data:`WEIGHTS_DIR`; manifests of another
    format are an error)."""
    out = []
    for manifest_path in sorted(Path(WEIGHTS_DIR if folder is None else folder).glob("*.json")):
        try:
            m = json.loads(manifest_path.read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"{manifest_path}: not a readable shipped-weights manifest ({exc})") from exc
        if m.get("format") != MANIFEST_FORMAT:
            raise InputError(f"{manifest_path}: expected a manifest of format {MANIFEST_FORMAT}, got {m.get('format')!r}")
        pt = manifest_path.parent / str(m.get("file", ""))
        if not m.get("file") or not pt.is_file():
            raise InputError(f"{manifest_path}: its checkpoint {m.get('file')!r} is missing")
        out.append(Shipped(pt, m))
    return out


def find(index: list[Shipped], key: str) -> Shipped | None:
    return next((s for s in index if s.manifest["key"] == key), None)


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(d, Mapping):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out |= _flat(v, f"{prefix}.{k}" if prefix else str(k))
    return out


def why_not(index: list[Shipped], row: str, scope: str, method_config: Mapping[str, Any], seed: int,
            fit: Mapping[str, Any] | None) -> str | None:
    """Why the row ``row`` (``model:variant``) trains although a fit of its ``scope`` is shipped
    for it, or None when none is. ``fit`` is None when its data are not the built-in scenes."""
    mine = [s for s in index if s.manifest["row"] == row and s.manifest["fit"]["scope"] == scope]
    if not mine:
        return None
    if fit is None:
        return "its data are not the built-in scenes the shipped weights were trained on"
    if all(s.manifest["seed"] != seed for s in mine):
        return f"seed {seed}, the shipped weights' is {mine[0].manifest['seed']}"
    ours = _flat(to_plain({k: v for k, v in dict(method_config).items() if k != "checkpoint_sha256"}))
    theirs = _flat(mine[0].manifest["method_config"])
    diff = sorted(k for k in ours.keys() | theirs.keys() if ours.get(k) != theirs.get(k))
    if diff:
        return "its configuration differs from the shipped weights' in " + ", ".join(diff[:6])
    return "the shipped weights were trained on other data (" + str(to_plain(mine[0].manifest["fit"])) + ")"


def probe_values(model: str, row_config: Mapping[str, Any], checkpoint: Path) -> dict[str, Any]:
    """The prediction of ``model`` (built with the row's configuration ``row_config``) with
    ``checkpoint`` on the first frames of the analytic toy street (:data:`PROBE_STREET`): its
    depth at :data:`PROBE_PIXELS` and mean depth (metres), and for sequence models the first
    pair's camera motion and mean mask."""
    import numpy as np

    from ..models.base import FitContext
    from ..models.sfmnet.toy_scene import toy_street
    from ..registry import create_model

    n, h, w, seed = PROBE_STREET
    method = create_model(model, **{**dict(row_config), "checkpoint": str(checkpoint)})
    ctx = FitContext(seed=0, device="cpu")
    method.fit([], ctx)
    pred = method.predict(toy_street(n, h, w, seed=seed), ctx)[0]
    out: dict[str, Any] = {"depth": [float(pred.depth[r, c]) for r, c in PROBE_PIXELS],
                           "mean_depth": float(np.mean(pred.depth))}
    if pred.cam1_from_cam0 is not None:
        out["cam1_from_cam0"] = np.asarray(pred.cam1_from_cam0, float)[:3].round(8).tolist()
    if pred.masks is not None:
        out["mean_mask"] = float(np.mean(pred.masks))
    return out


def probe_differences(expected: Mapping[str, Any], got: Mapping[str, Any], tol: float = PROBE_TOLERANCE) -> list[str]:
    """The probe entries of ``got`` that differ from ``expected`` by more than ``tol`` (relative
    to 1 + |expected|), named with both values."""
    import numpy as np

    bad = []
    for key in expected.keys() | got.keys():
        a, b = expected.get(key), got.get(key)
        if a is None or b is None:
            bad.append(f"{key}: {a!r} against {b!r}")
            continue
        a, b = np.asarray(a, float), np.asarray(b, float)
        if a.shape != b.shape or not np.all(np.abs(a - b) <= tol * (1.0 + np.abs(a))):
            bad.append(f"{key}: expected {a.tolist()}, got {b.tolist()}")
    return sorted(bad)


#: a trained fit's record in its work folder (written by the runner)
FIT_RECORD = "fit.json"


def fit_records(run_dirs) -> list[tuple[Path, dict[str, Any]]]:
    """(work folder, record) of every fit recorded under the ``.cache/fits`` of ``run_dirs``."""
    out = []
    for run_dir in run_dirs:
        for path in sorted((Path(run_dir) / ".cache" / "fits").glob(f"*/{FIT_RECORD}")):
            out.append((path.parent, json.loads(path.read_text())))
    return out


def shipped_name(record: Mapping[str, Any]) -> str:
    """The file name (no suffix) of a fit's shipped weights: its dataset(s), row and sequence."""
    fit = record["fit"]
    parts = ["+".join(d["fmt"] for d in fit["datasets"]), record["row"].rstrip(":").replace(":", "-")]
    if fit.get("sequence"):
        parts.append(fit["sequence"])
    return "-".join(parts)


def row_scores(run_dir: Path, suite: str, row: str, sequence: str | None = None) -> dict[str, str]:
    """The row's figures as ``run_dir/<suite>/table.csv`` prints them (column -> cell), without
    the paper's columns; with ``sequence`` only that sequence's columns."""
    import csv

    skip = {"method", "supervision", "scale protocol", "status", "note", "status detail"}
    with open(Path(run_dir) / suite / "table.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            if r["method"] == row:
                return {k: v for k, v in r.items() if k not in skip and not k.endswith("(paper)")
                        and (sequence is None or k.startswith(sequence + " "))}
    return {}


def serving_suites(row: str, fit: Mapping[str, Any]) -> list[str]:
    """The suites with a row ``row`` whose fit is of ``fit``'s scope on the same datasets."""
    from ..suites import SUITES
    from ..suites.spec import FitScope

    fmts = sorted(d["fmt"] for d in fit["datasets"])
    out = []
    for name, suite in SUITES.items():
        refs = suite.train if suite.fit_scope is FitScope.TRAIN_SPLIT else suite.test
        if suite.fit_scope.value == fit["scope"] and any(m.label == row for m in suite.methods) \
                and sorted(r.fmt for r in refs) == fmts:
            out.append(name)
    return out


def ship(run_dirs, command: str, dest: Path | None = None, half: bool = True,
         only: set[str] | None = None) -> list[Path]:
    """Ship every fit on built-in data recorded under ``run_dirs`` (runs of ``sfmbench run
    --retrain``; ``command`` is what produced them, for the manifest, with ``{suite}`` standing for
    the suite of the run that fitted it) into ``dest``: the
    checkpoint without its optimizer state, its floating tensors in half precision with ``half``,
    and its manifest; with ``only``, the fits of those names (:func:`shipped_name`) alone.
    Returns the manifests written."""
    import torch

    from ..io.atomic import atomic_path, write_json
    from . import data as D

    written = []
    fingerprints: dict[Path, str] = {}
    records = fit_records(run_dirs)
    for work, rec in records:
        if rec.get("fit") is None or not rec.get("checkpoint"):
            continue
        key = fit_key(rec["model"], rec["method_config"], rec["seed"], rec["fit"])
        suites = serving_suites(rec["row"], rec["fit"])
        name = shipped_name(rec)
        if only is not None and name not in only:
            continue
        source = Path(rec["checkpoint"])
        pt = Path(WEIGHTS_DIR if dest is None else dest) / f"{name}{source.suffix}"
        pt.parent.mkdir(parents=True, exist_ok=True)
        steps = None
        if source.suffix == ".pt":   # an SfM-Net checkpoint: no optimizer state, maybe half precision
            ckpt = torch.load(source, map_location="cpu", weights_only=True)
            slim = {k: v for k, v in ckpt.items() if k not in ("optimizer", "history")}
            if half:
                slim["model"] = {k: v.half() if v.is_floating_point() else v for k, v in ckpt["model"].items()}
            steps = int(ckpt["step"])
            with atomic_path(pt) as tmp:
                torch.save(slim, tmp)
        else:   # a floor's fit, as it is
            with atomic_path(pt) as tmp:
                Path(tmp).write_bytes(source.read_bytes())
        fit = rec["fit"]
        roots = [D.builtin_root(d["fmt"], d["preset"], d["data_seed"]) for d in fit["datasets"]]
        for root in roots:   # one hash of a dataset's every byte, however many fits it trained
            if root not in fingerprints:
                fingerprints[root] = D.content_fingerprint(root)
        manifest = {
            "format": MANIFEST_FORMAT, "file": pt.name, "key": key, "row": rec["row"], "model": rec["model"],
            "suites": suites,
            "row_config": rec["row_config"], "method_config": rec["method_config"], "seed": rec["seed"], "fit": fit,
            "command": command.format(suite=rec["suite"]), "steps": steps, "threads": rec["threads"],
            "precision": ("float16" if half else "float32") if steps else None,
            "data_fingerprint": {str(d["fmt"]): fingerprints[root] for d, root in zip(fit["datasets"], roots)},
            # the figures of the run that fitted it (its work folder is <run>/.cache/fits/<key>)
            "scores": {rec["suite"]: row_scores(work.parents[2], rec["suite"], rec["row"], fit.get("sequence"))},
            "probe": probe_values(rec["model"], rec["row_config"], pt),
        }
        write_json(pt.with_suffix(".json"), manifest)
        written.append(pt.with_suffix(".json"))
    return written
