"""Rows from files: ``sfmbench run --suite S --results NAME=DIR[:SCALE]``.

A researcher who ran ORB-SLAM, DSO or a network elsewhere has trajectory files, depth maps or
masks; a ``--results`` row puts them in a suite's table through the same validation and
scoring as any method. The row is a :class:`ResultsFolder` method (entry point ``results``)
that reads, per test sequence (``<base>`` is ``DIR/<kind>/`` where that folder exists, else
``DIR`` itself, so a row's export folder of ``sfmbench run`` is a valid ``DIR``):

* pose: ``<base>/<sequence>.tum`` (TUM ``t tx ty tz qx qy qz qw``, world_from_cam), or for the
  KITTI datasets ``<sequence>.kitti`` / ``<sequence>.txt`` (one 3x4 a line, one per frame; the
  KITTI server's ``NN.txt``). A TUM file's stamps are matched to the frames' timestamps (the
  frame index where a dataset has none), nearest within :data:`MAX_STAMP_DIFFERENCE_S` (the TUM
  tools' association radius); ``cam1_from_cam0 = inv(P_{i+1}) P_i``. A file may also be named by
  the sequence's short name (``freiburg1_xyz.tum`` for ``rgbd_dataset_freiburg1_xyz``).
* depth: ``<base>/<dataset>/<frame>.npy|.npz|.png`` or ``<base>/<dataset>/<sequence>/<frame>.*``
  (``sfmbench.evaluate.prediction_io.read_depth_file``; metres).
* masks: ``<base>/<dataset>/[<sequence>/]<frame>.npy`` (KxHxW) or ``<frame>_<k>.png``
  (``read_mask_set``).
* flow: ``<base>/<dataset>/[<sequence>/]<frame>.png|.flo|.npy`` (KITTI 16-bit PNG, Middlebury,
  HxWx2; ``sfmbench.io.flow_files.read_flow``) for the first frame of each pair; pixels the file
  marks as missing are filled as the KITTI devkit fills a submission
  (``sfmbench.metrics.flow.fill_missing``), with ``info["density"]``.

A missing sequence is an error of that sequence; a frame the suite scores without a file is an
error naming the file looked for (``Method.predicts_every_frame``: the harness checks it).
The scale protocol comes from ``:SCALE`` (``metric``, ``median``, ``scale-invariant``,
``gt_pair``, ``sim3`` or a protocol's full name), else from ``DIR/sfmbench_row.json`` (which
``sfmbench run`` writes into every row's export folder, with the row's supervision and note),
else ``metric``. Where the file does not say, the supervision is ``unknown``.
"""
from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..data.tum_rgbd import MAX_DIFFERENCE_S
from ..errors import InputError, PluginError
from ..models.base import FitContext, Method
from ..scale import ScaleProtocol
from ..suites.spec import TASK_SCALES, MethodSpec, Suite, Task
from ..types import Prediction, Sequence, Supervision

MODEL = "results"
ROW_FILE = "sfmbench_row.json"
#: The TUM tools' association radius (associate.py's default max difference, seconds).
MAX_STAMP_DIFFERENCE_S = MAX_DIFFERENCE_S
KIND_FOLDER = {Task.POSE: "trajectories", Task.DEPTH: "predictions", Task.MASKS: "masks", Task.FLOW: "flow"}
KITTI_FORMATS = ("kitti_raw", "kitti_stereo_2012", "kitti_stereo_2015", "kitti_odometry")
DEPTH_SUFFIXES = (".npy", ".npz", ".png")
NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
SCALE_ALIASES = {"metric": ScaleProtocol.METRIC, "median": ScaleProtocol.MEDIAN,
                 "scale-invariant": ScaleProtocol.SCALE_INVARIANT, "gt_pair": ScaleProtocol.GT_PAIR_NORM,
                 "sim3": ScaleProtocol.SIM3, "n/a": ScaleProtocol.NOT_APPLICABLE}


def parse_scale(text: str, where: str) -> ScaleProtocol:
    """A scale protocol from its alias or full name (``median``, ``median-scaled``, ...)."""
    if text in SCALE_ALIASES:
        return SCALE_ALIASES[text]
    try:
        return ScaleProtocol(text)
    except ValueError:
        known = ", ".join([*SCALE_ALIASES, *(p.value for p in ScaleProtocol if p.value not in SCALE_ALIASES)])
        raise InputError(f"{where}: unknown scale protocol {text!r} (known: {known})") from None


def parse_results_arg(text: str) -> tuple[str, Path, ScaleProtocol | None]:
    """``NAME=DIR[:SCALE]`` -> (name, folder, scale or None). The ``:SCALE`` suffix is taken only
    when it names a protocol, so a folder with a colon in its path still works."""
    name, sep, rest = text.partition("=")
    if not sep or not name or not rest:
        raise InputError(f"--results {text!r}: expected NAME=DIR or NAME=DIR:SCALE")
    if not NAME_RE.match(name):
        raise InputError(f"--results {text!r}: the row name may hold letters, digits, '_', '.' and '-' only")
    scale = None
    head, colon, tail = rest.rpartition(":")
    if colon and (tail in SCALE_ALIASES or tail in {p.value for p in ScaleProtocol}):
        rest, scale = head, parse_scale(tail, f"--results {text!r}")
    folder = Path(rest).expanduser()
    if not folder.is_dir():
        raise InputError(f"--results {text!r}: {folder} is not a folder")
    return name, folder.resolve(), scale


def read_row_file(folder: Path) -> dict[str, Any]:
    """``DIR/sfmbench_row.json`` as a dict ({} where there is none)."""
    path = folder / ROW_FILE
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a JSON object ({exc})") from exc
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object with 'scale', 'supervision', 'note'")
    return data


def row_file_text(spec: MethodSpec, suite: str) -> str:
    """What ``sfmbench run`` writes as a row's ``sfmbench_row.json``."""
    return json.dumps({"suite": suite, "row": spec.label, "scale": spec.scale.value,
                       "supervision": sorted(s.value for s in spec.supervision), "note": spec.note},
                      indent=2, sort_keys=True) + "\n"


def results_spec(suite: Suite, name: str, folder: Path, scale: ScaleProtocol | None) -> MethodSpec:
    """The table row ``results:NAME`` of ``suite`` reading ``folder``; beside the paper's numbers
    when NAME is one of the suite's paper keys (``tum_baseline``)."""
    info = read_row_file(folder)
    where = f"--results {name}={folder}"
    if scale is None:
        scale = parse_scale(str(info["scale"]), f"{folder / ROW_FILE}") if "scale" in info else (
            ScaleProtocol.NOT_APPLICABLE if suite.task in (Task.MASKS, Task.FLOW) else ScaleProtocol.METRIC)
    if scale not in TASK_SCALES[suite.task]:
        raise InputError(f"{where}: suite {suite.name} scores {suite.task.value}, whose rows take the scale "
                         f"protocols {', '.join(s.value for s in TASK_SCALES[suite.task])}; not {scale.value}")
    try:
        supervision = frozenset(Supervision(s) for s in info.get("supervision", [Supervision.UNKNOWN.value]))
    except ValueError as exc:
        raise InputError(f"{folder / ROW_FILE}: {exc}") from exc
    origin = f"read from {folder}" + (f" (the files of {info['suite']} row {info['row']})" if info.get("row") else "")
    note = "; ".join(x for x in (origin, str(info.get("note", ""))) if x)
    paper_key = name if any(key[0] == name for key in suite.paper) or name in suite.paper_rows else None
    return MethodSpec(MODEL, name, config={"path": str(folder), "task": suite.task.value}, supervision=supervision,
                      scale=scale, paper_key=paper_key, note=note)


def _base(folder: Path, task: Task) -> Path:
    sub = folder / KIND_FOLDER[task]
    return sub if sub.is_dir() else folder


def _trajectory_file(folder: Path, seq: Sequence, suffixes: tuple[str, ...]) -> Path:
    """The trajectory file of ``seq`` in ``folder``: ``<name><suffix>`` for the first suffix of
    ``suffixes`` that has one (``sfmbench run`` writes ``.tum`` and ``.kitti`` side by side), the
    name being the sequence's or the end of it after an underscore (``freiburg1_xyz.tum``)."""
    if not folder.is_dir():
        raise PluginError(f"{folder}: not a folder (expected the trajectory files of the sequences)")
    files = [p for p in sorted(folder.iterdir()) if p.is_file()]
    for suffix in suffixes:
        found = [p for p in files if p.suffix == suffix and (p.stem == seq.name or seq.name.endswith("_" + p.stem))]
        if len(found) > 1:
            raise PluginError(f"{folder}: {len(found)} files for sequence {seq.name}: {', '.join(p.name for p in found)}")
        if found:
            return found[0]
    expected = " or ".join(f"{seq.name}{s}" for s in suffixes)
    raise PluginError(f"{folder}: no trajectory file for sequence {seq.name} (expected {expected})")


class ResultsFolder(Method):
    """Predictions read from a folder (see the module docstring)."""

    name = MODEL
    supervision = frozenset({Supervision.UNKNOWN})
    #: every frame the suite scores needs a file (sfmbench.runner.validate checks it)
    predicts_every_frame = True

    def __init__(self, path: str, task: str = Task.DEPTH.value):
        self.path = Path(path)
        self.task = Task(task)
        if not self.path.is_dir():
            raise PluginError(f"results: {self.path} is not a folder")
        self.capabilities = frozenset({self.task.capability})

    def config(self) -> dict[str, Any]:
        from ..runner.data import fingerprint

        return {"name": self.name, "path": str(self.path), "task": self.task.value, "files": fingerprint(self.path)}

    def predict(self, sequence: Sequence, ctx: FitContext) -> list[Prediction]:
        base = _base(self.path, self.task)
        if self.task is Task.POSE:
            return self._poses(base, sequence)
        folder = base / sequence.dataset
        if not folder.is_dir():
            runs = sorted(p.name for p in base.iterdir() if p.is_dir() and (p / sequence.dataset).is_dir())
            hint = (f"; this looks like a run's suite folder: give one row's, e.g. {base / runs[0]} "
                    f"(rows: {', '.join(runs)})") if runs else ""
            raise PluginError(f"{folder}: not a folder (expected the {self.task.value} files of {sequence.dataset}){hint}")
        names = sequence.frames.names or [f.name for f in sequence.frames]
        if self.task is Task.DEPTH:
            return [self._depth(folder, sequence.name, n) for n in names]
        if self.task is Task.FLOW:
            return [*(self._flow(folder, sequence.name, n) for n in names[:-1]), Prediction()]
        return [self._masks(folder, sequence.name, n) for n in names]

    # --- per kind ------------------------------------------------------------------------------
    @staticmethod
    def _depth(folder: Path, seq: str, frame: str) -> Prediction:
        from .prediction_io import read_depth_file

        found = _read_frame_file(folder, seq, frame, DEPTH_SUFFIXES, read_depth_file)
        if found is None:
            return Prediction(info={"missing": f"{folder / frame}.npy (or .npz, .png; or under {seq}/)"})
        path, depth = found
        return Prediction(depth=depth, info={"file": str(path)})

    @staticmethod
    def _flow(folder: Path, seq: str, frame: str) -> Prediction:
        from ..io.flow_files import FLOW_SUFFIXES, read_flow
        from ..metrics.flow import fill_missing

        found = _read_frame_file(folder, seq, frame, FLOW_SUFFIXES, read_flow)
        if found is None:
            return Prediction(info={"missing": f"{folder / frame}.png (or .flo, .npy; or under {seq}/)"})
        path, (flow, valid) = found
        return Prediction(flow=fill_missing(flow, valid), info={"file": str(path), "density": float(valid.mean())})

    @staticmethod
    def _masks(folder: Path, seq: str, frame: str) -> Prediction:
        from .prediction_io import read_mask_set

        for sub in (folder / seq, folder):
            if (sub / f"{frame}.npy").is_file() or any(sub.glob(f"{frame}_*.png")):
                try:
                    return Prediction(masks=read_mask_set(sub, frame), info={"file": str(sub / frame)})
                except InputError as exc:
                    raise PluginError(str(exc)) from exc
        return Prediction(info={"missing": f"{folder / frame}.npy (or {frame}_<k>.png; or under {seq}/)"})

    def _poses(self, base: Path, seq: Sequence) -> list[Prediction]:
        from ..data.kitti_format import read_kitti_poses
        from ..data.tum_format import read_tum_trajectory
        from ..geometry.transforms import se3_inverse

        kitti = seq.dataset in KITTI_FORMATS
        path = _trajectory_file(base, seq, (".kitti", ".txt", ".tum") if kitti else (".tum", ".txt"))
        n = len(seq.frames)
        if kitti and path.suffix in (".kitti", ".txt"):
            poses = read_kitti_poses(path, PluginError)
            if poses.shape[0] != n:
                raise PluginError(f"{path}: {poses.shape[0]} poses for the {n} frames of {seq.name} (a KITTI file "
                                  "holds one pose per frame, from frame 0)")
        else:
            stamps, all_poses = read_tum_trajectory(path, PluginError)
            poses = _at_frame_stamps(path, stamps, all_poses, seq)
        out = [Prediction(cam1_from_cam0=se3_inverse(poses[i + 1]) @ poses[i], info={"file": str(path)})
               for i in range(n - 1)]
        return [*out, Prediction(info={"file": str(path)})]


def _read_frame_file(folder: Path, seq: str, frame: str, suffixes: tuple[str, ...], read):
    """(path, ``read(path)``) of the frame's file (:func:`_frame_file`), None without one; a
    file that ``read`` refuses (InputError) is the plugin's error (PluginError, its message)."""
    path = _frame_file(folder, seq, frame, suffixes)
    if path is None:
        return None
    try:
        return path, read(path)
    except InputError as exc:
        raise PluginError(str(exc)) from exc


def _frame_file(folder: Path, seq: str, frame: str, suffixes: tuple[str, ...]) -> Path | None:
    """``<folder>/<seq>/<frame><suffix>`` or else ``<folder>/<frame><suffix>`` for the one suffix
    of ``suffixes`` that exists there (None: no file; two: a PluginError naming both)."""
    for stem in (folder / seq / frame, folder / frame):
        found = [stem.with_name(stem.name + s) for s in suffixes if stem.with_name(stem.name + s).is_file()]
        if len(found) > 1:
            raise PluginError(f"{stem.parent}: two files for frame {frame}: {', '.join(p.name for p in found)}")
        if found:
            return found[0]
    return None


def _at_frame_stamps(path: Path, stamps: np.ndarray, poses: np.ndarray, seq: Sequence) -> np.ndarray:
    """The poses of ``path`` at the frames of ``seq``: the nearest stamp to each frame's timestamp
    (its index where the frame has none) within :data:`MAX_STAMP_DIFFERENCE_S`."""
    from ..data.tum_rgbd import nearest_stamps

    order = np.argsort(stamps, kind="stable")
    stamps, poses = stamps[order], poses[order]
    dup = np.nonzero(np.diff(stamps) == 0)[0]
    if dup.size:
        raise PluginError(f"{path}: the stamp {stamps[dup[0]]:.6f} appears twice (one pose per stamp)")
    names, query = [], []
    for i, frame in enumerate(seq.frames):   # one frame at a time: only its name and time are kept
        names.append(frame.name)
        query.append(float(i) if frame.timestamp is None else float(frame.timestamp))
    idx = nearest_stamps(np.array(query), stamps, MAX_STAMP_DIFFERENCE_S)
    missing = np.nonzero(idx < 0)[0]
    if missing.size:
        k = int(missing[0])
        raise PluginError(f"{path}: no pose within {MAX_STAMP_DIFFERENCE_S} s of frame {names[k]} "
                          f"(stamp {query[k]:.6f}) of {seq.name}; {missing.size} of {len(names)} frames have none "
                          f"(the file covers {stamps[0]:.6f}..{stamps[-1]:.6f})")
    return poses[idx]
