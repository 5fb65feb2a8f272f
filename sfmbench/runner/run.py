"""``sfmbench run``: fit, predict, cache, score, export; then the report stage writes tables.

The data flow, per suite:

1. resolve the data (``runner.data``) and fingerprint it;
2. per table row (a :class:`~sfmbench.suites.MethodSpec`): create the model through the
   entry-point registry; skip it with the reason when it lacks the suite's capability;
3. per test sequence, look the entry up in the result cache (key: suite, row, model config,
   code version, profile, seed, device, data fingerprints, sequence); for the missing ones fit
   (once on the training split, or per sequence, as the suite says) and predict, validate,
   and store atomically. A model that fails to import, fit or predict gives a failed row (or
   a failed sequence) with its error; the rest of the run goes on;
4. score every entry from the cache only (``runner.scoring``), export trajectories and depth;
5. the report stage (``sfmbench.report``) pivots the long-form records into the paper's layout:
   ``table.md`` / ``table.csv``, ``results.csv``, figures and ``manifest.json``.

Resuming after any interruption is rerunning the same command: finished entries are read
back, so the tables are identical to an uninterrupted run's.
"""
from __future__ import annotations

import inspect
import os
import random
import shutil
import sys
import time
import traceback
from collections.abc import Callable, Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DatasetError, OutputError, SfmbenchError
from ..models.base import ConfirmFn, FitContext, Method, declared_scale
from ..registry import available_models, create_model, load_factory
from ..report import records as R
from ..report.records import Record
from ..suites.spec import FitScope, MethodSpec, Profile, Suite, Task, default_protocol
from ..types import LazyFrames, Sequence, Supervision
from ..evaluate.results_rows import ROW_FILE, row_file_text
from ..io.atomic import DISK_FULL_ERRNOS, output_error, write_json, write_text
from ..io.hashing import file_sha256
from . import data as D
from .cache import HARNESS_CACHE_VERSION, ResultStore, code_version, stable_hash, to_plain
from .exports import (frame_keys, write_depth, write_flow, write_ground_truth_trajectory, write_kitti_results,
                      write_masks, write_trajectory)
from .outcome import (KIND_OF_RECORD, RECORD_OF_KIND, STATUS_FAILED, STATUS_SKIPPED, Failure, FailureKind,
                      expected_frames, kind_of, row_outcome)
from . import shipped as SH
from .output import CACHE_DIRNAME, output_session
from .scoring import moving_mask_for, score
from .threads import thread_count, threads_change_results
from .unit_lock import unit_lock
from .validate import validate_predictions

#: trajectories/<this>/<sequence>.tum holds the ground truth beside the methods' estimates.
GROUND_TRUTH_DIR = "groundtruth"
#: OUT/<suite>/<this>/<row>/<NN>.txt: KITTI odometry trajectories in the server's format.
KITTI_RESULTS_DIR = "kitti_results"
#: The folders of OUT/<suite>/ that hold one subfolder of exports per row.
EXPORT_DIRS = ("predictions", "trajectories", "masks", "flow", KITTI_RESULTS_DIR)


@dataclass
class Entry:
    """One (row, dataset, sequence) step."""

    spec: MethodSpec
    fmt: str
    sequence: Sequence          # full ground truth (never given to a method)
    inputs: frozenset[str]      # test-time inputs: the dataset's and the row's grant
    key: str = ""
    error: str | None = None
    #: why ``error`` happened: the test data (INPUT) or the method (METHOD); see runner.outcome
    kind: FailureKind | None = None
    timing_s: float | None = None
    cached: bool = False
    #: the cached (predictions, meta), read once when the row checks its cache
    loaded: tuple[list, dict] | None = None
    #: a per-sequence fit's shipped weights (None: it trains)
    shipped: SH.Shipped | None = None


@dataclass
class RowResult:
    spec: MethodSpec
    status: str = "ok"
    error: str | None = None
    config_hash: str | None = None
    fit_hash: str | None = None
    code: dict[str, str] = field(default_factory=dict)
    fit_s: float | None = None
    checkpoint: str | None = None
    #: the row's configuration (the suite's, the profile's, a shipped or given checkpoint)
    config: dict[str, Any] = field(default_factory=dict)
    #: where a learned row's weights come from (shipped, given, or trained here and why), for the table
    weights: str | None = None
    entries: list[Entry] = field(default_factory=list)
    #: torch's CPU thread count in the row's cache key (None where its results do not depend on it)
    threads: int | None = None
    #: frames the row is scored on, and those not scored because of a failure (set by collect)
    frames_expected: int = 0
    frames_failed: int = 0
    #: why the row's one fit failed (runner.parallel hands it to the entries that needed the fit)
    fit_kind: FailureKind | None = None


@dataclass
class SuiteRun:
    """What one suite's run produced (the report stage renders it)."""

    suite: Suite
    profile: Profile
    out_dir: Path
    seed: int
    device: str
    sources: dict[str, D.DataSource]
    fingerprints: dict[str, str]
    rows: list[RowResult]
    records: list[Record]
    timings: dict[str, float]
    test_sets: dict[str, list[Sequence]]
    predictions: dict[tuple[str, str, str], list] = field(default_factory=dict)
    #: git state of the source tree when the run started (its code was imported then)
    git_at_start: dict[str, Any] = field(default_factory=dict)
    #: format -> the loader options in effect (the suite's, --data-option, environment)
    data_options: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: (format, why) of the suite's test datasets not run (--datasets)
    skipped_datasets: list[tuple[str, str]] = field(default_factory=list)
    #: how the units ran: {"jobs": 1} serially, else runner.parallel's description (manifest)
    execution: dict[str, Any] = field(default_factory=lambda: {"jobs": 1})


def select_rows(suite: Suite, models: SequenceABC[str] | None) -> list[MethodSpec]:
    """The suite's rows, or those of ``models`` (a model named there but not in the preset gets
    a default row granted the supervision the model declares)."""
    if not models:
        return list(suite.methods)
    registered = available_models()
    rows: list[MethodSpec] = []
    for name in dict.fromkeys(models):  # a name given twice is one row
        matched = [s for s in suite.methods if name in (s.model, s.label)]
        if matched:
            rows.extend(m for m in matched if m not in rows)
            continue
        if name not in registered:
            create_model(name)  # raises PluginError with close matches
        rows.append(MethodSpec(name, supervision=frozenset(), note="not in the suite preset"))
    return rows


def _frame_names_hash(seq: Sequence) -> str | None:
    """A hash of the sequence's frame names (another split of one drive may pick as many frames,
    not the same ones), without decoding a lazily loaded frame; None where they are unknown."""
    names = getattr(seq.frames, "names", None)
    if names is None and not isinstance(seq.frames, LazyFrames):
        names = [f.name for f in seq.frames]
    return stable_hash(list(names)) if names is not None else None


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(seed)


def _checkpoint_origin(path: Any) -> str | None:
    """"shipped (<path inside the package>)" for a checkpoint shipped in sfmbench, "given (<path>)"
    for any other, None without one."""
    if not path:
        return None
    import sfmbench

    package = Path(sfmbench.__file__).resolve().parent
    p = Path(str(path)).resolve()
    try:
        return f"shipped ({p.relative_to(package.parent).as_posix()})"
    except ValueError:
        return f"given ({p})"


def _error_text(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}"
    return " ".join(text.split())[:500]


def _stop_on_output_failure(exc: BaseException, where: Path) -> None:
    """Raise an OutputError when ``exc`` is one (a cache or checkpoint write failed) or a full disk
    raised inside a method: the other entries could not be stored either, so the run stops; the
    entries already stored are kept and a rerun resumes from them."""
    if isinstance(exc, OutputError):
        raise exc
    if isinstance(exc, OSError) and exc.errno in DISK_FULL_ERRNOS:
        raise output_error(exc.filename or where, exc) from exc


def row_config(spec: MethodSpec, profile: str) -> dict[str, Any]:
    """A row's model configuration in ``profile``: the suite's, then the profile's for the row; a
    factory with a ``profile`` keyword gets the profile's name."""
    config = {**dict(spec.config), **dict(spec.profile_config.get(profile, {}))}
    if "profile" not in config:
        try:
            params = inspect.signature(load_factory(spec.model)).parameters
        except (SfmbenchError, TypeError, ValueError):
            return config
        if "profile" in params:
            config["profile"] = profile
    return config


class Runner:
    """Runs one suite. Use :func:`run_suite`."""

    def __init__(self, suite: Suite, profile: Profile, *, out: Path, data_root: str | Path | None, seed: int,
                 device: str, retrain: bool, models: SequenceABC[str] | None, progress: bool,
                 environ: Mapping[str, str] | None, log: Callable[[str], None],
                 data_options: Mapping[str, Mapping[str, Any]] | None = None,
                 only_datasets: SequenceABC[str] | None = None, sequences: SequenceABC[str] | None = None,
                 confirm: ConfirmFn | None = None, weights: Mapping[str, str] | None = None,
                 threads: int | None = None):
        self.suite, self.profile, self.out = suite, profile, Path(out)
        #: the torch thread count the units run with, where not this process's (runner.parallel)
        self.threads = threads
        #: a list: rows' missing entries are planned into it (runner.parallel), not computed here
        self.deferred: list[tuple] | None = None
        #: False: every entry is planned as missing (a worker reads only the entry it computes)
        self.read_cache = True
        self.git_at_start: dict[str, Any] = {}
        self.t_start = time.perf_counter()
        #: row label -> a checkpoint given for it (``--weights``)
        self.weights = dict(weights or {})
        self._shipped_index: list[SH.Shipped] | None = None
        self.confirm = confirm
        self.data_root, self.seed, self.device, self.retrain = data_root, int(seed), device, bool(retrain)
        self.models, self.progress, self.environ, self.log = models, progress, environ, log
        self.data_options = {fmt: dict(opts) for fmt, opts in (data_options or {}).items()}
        self.sequences = list(sequences) if sequences else None
        self.test_refs, self.skipped_datasets = D.select_test_datasets(suite, only_datasets)
        self.store = ResultStore(self.out / CACHE_DIRNAME / "predictions", log=log)
        self.timings: dict[str, float] = {}
        self._train_cache: list[Sequence] | None = None
        self._given: dict[str, SequenceABC[Sequence]] = {}
        self.sources: dict[str, D.DataSource] = {}
        self.fingerprints: dict[str, str] = {}
        self.options: dict[str, dict[str, Any]] = {}

    # --- data ---------------------------------------------------------------------------
    def resolve(self, given: Mapping[str, SequenceABC[Sequence]] | None = None, preflight: bool = True) -> None:
        """Resolve and load the test datasets; the training datasets wait until a row learns
        (:meth:`resolve_training`), so a suite runs with the data of the rows it runs.
        ``preflight=False`` skips the check of the test files (a worker: the client checked them)."""
        t0 = time.perf_counter()
        self._given = dict(given or {})
        self._resolve([r.fmt for r in self.test_refs])
        self.test_sets = {}
        for ref in self.test_refs:
            if ref.fmt in self._given:
                seqs = sorted(self._given[ref.fmt], key=lambda s: s.name)
                if self.sequences:
                    seqs = [s for s in seqs if any(D.sequence_matches(s.name, n) for n in self.sequences)]
                seqs = seqs[: self.profile.max_test_sequences]
                if self.profile.max_frames is not None:
                    seqs = [D.truncate(s, self.profile.max_frames) for s in seqs]
                self.test_sets[ref.fmt] = seqs
            else:
                self.test_sets[ref.fmt] = D.load_sequences(
                    self.sources[ref.fmt], split=ref.split, names=ref.sequences,
                    max_sequences=self.profile.max_test_sequences, max_frames=self.profile.max_frames,
                    options=self.options[ref.fmt], chosen=self.sequences)
        if preflight:   # bad files refused before any row computes
            D.preflight_test_sets(self.test_sets, self.sources)
        self.timings["data_s"] = time.perf_counter() - t0

    def _resolve(self, formats: SequenceABC[str]) -> None:
        """Sources, fingerprints and effective loader options of ``formats`` not resolved yet."""
        todo = [f for f in dict.fromkeys(formats) if f not in self.sources]
        for fmt in todo:
            ref = next(r for r in (*self.suite.train, *self.suite.test) if r.fmt == fmt)
            self.options[fmt] = D.effective_options(ref, self.data_options.get(fmt), self.environ)
        real = [f for f in todo if f not in self._given]
        for fmt, src in D.resolve_sources(real, data_root=self.data_root, preset=self.profile.synth_preset,
                                          environ=self.environ, options=self.options).items():
            self.sources[fmt] = src
            self.fingerprints[fmt] = D.fingerprint(src.root)
        for fmt in todo:
            if fmt in self._given:
                self.sources[fmt] = D.DataSource(fmt, Path("."), D.SOURCE_GIVEN, "sequences given in code")
                self.fingerprints[fmt] = D.sequences_fingerprint(self._given[fmt])

    def resolve_training(self) -> None:
        """Resolve the training datasets (a DatasetError here fails the learning row that asked)."""
        t0 = time.perf_counter()
        try:
            self._resolve([r.fmt for r in self.suite.train])
        except DatasetError as exc:
            labels = ", ".join(r.label for r in self.suite.train)
            raise DatasetError(f"the training data of the rows that learn ({labels}): {exc}") from exc
        self.timings["train_data_s"] = self.timings.get("train_data_s", 0.0) + time.perf_counter() - t0

    def train_sequences(self) -> list[Sequence]:
        if self._train_cache is None:
            self.resolve_training()
            seqs: list[Sequence] = []
            for ref in self.suite.train:
                if ref.fmt in self._given:
                    seqs += list(self._given[ref.fmt])[: self.profile.max_train_sequences]
                    continue
                seqs += D.load_sequences(self.sources[ref.fmt], split=ref.split,
                                         max_sequences=self.profile.max_train_sequences,
                                         max_frames=None, options=self.options[ref.fmt])
            self._train_cache = seqs
        return self._train_cache

    # --- keys ---------------------------------------------------------------------------
    def _row_identity(self, spec: MethodSpec, method: Method, granted: frozenset[Supervision],
                      config: Mapping[str, Any]) -> dict[str, Any]:
        ident = {
            "harness": HARNESS_CACHE_VERSION, "suite": self.suite.name, "task": self.suite.task,
            "model": spec.model, "variant": spec.variant,
            # a checkpoint by its content (method_config's hash of it), not by where this clone keeps it
            "spec_config": {k: v for k, v in config.items() if k != "checkpoint"},
            "method_config": method.config(), "code": code_version(method), "granted": granted,
            "profile": self.profile.name, "method_options": dict(self.profile.method_options),
            "seed": self.seed, "device": self.device,
        }
        if threads_change_results(method):   # torch CPU results differ with the thread count
            ident["torch_threads"] = self.threads or thread_count()
        return ident

    def _fit_identity(self, method: Method, scope: FitScope, config: Mapping[str, Any]) -> dict[str, Any] | None:
        if not method.learns:
            return None
        ident: dict[str, Any] = {"scope": scope, "retrain": self.retrain}
        if config.get("checkpoint"):   # loaded, not fitted: no training data is resolved or read
            ident["checkpoint"] = file_sha256(str(config["checkpoint"]))
        elif scope is FitScope.TRAIN_SPLIT:
            self.resolve_training()
            ident["train"] = [(r.fmt, r.split, self.options[r.fmt], self.fingerprints[r.fmt]) for r in self.suite.train]
            ident["max_train_sequences"] = self.profile.max_train_sequences
        elif scope is FitScope.TEST_IMAGES:
            ident["test"] = sorted((fmt, self.fingerprints[fmt], [s.name for s in seqs])
                                   for fmt, seqs in self.test_sets.items())
            ident["max_frames"] = self.profile.max_frames
        return ident

    def _config(self, spec: MethodSpec) -> dict[str, Any]:
        """The row's configuration (:func:`row_config`), with ``--retrain`` dropping a preset
        checkpoint and ``--weights`` giving one."""
        config = row_config(spec, self.profile.name)
        if self.retrain:  # --retrain: train from scratch instead of loading a shipped checkpoint
            config.pop("checkpoint", None)
        if spec.label in self.weights:   # --weights ROW=PATH
            config["checkpoint"] = self.weights[spec.label]
        return config

    def _ctx(self, work: Path | None) -> FitContext:
        options = {**dict(self.profile.method_options), "retrain": self.retrain}
        return FitContext(seed=self.seed, device=self.device, work_dir=None if work is None else str(work),
                          # With progress bars on, ctx.log is None: methods may draw their own (tqdm).
                          profile=self.profile.name, log=None if self.progress else self.log, options=options,
                          confirm=self.confirm)

    # --- shipped weights ----------------------------------------------------------------
    def _builtin(self, fmt: str) -> bool:
        """Whether ``fmt`` is (or, not resolved yet, would be) read from the built-in scenes."""
        if fmt in self.sources:
            return self.sources[fmt].kind == D.SOURCE_BUILTIN
        var = D.ENV_VARS.get(fmt)
        environ = os.environ if self.environ is None else self.environ
        return fmt not in self._given and self.data_root is None and not (var and environ.get(var))

    def _fit_data(self, scope: FitScope, fmt: str | None = None, seq: Sequence | None = None) -> dict | None:
        """The ``fit`` part of a shipped-weights key for this run's data (None unless built-in)."""
        if scope is FitScope.TRAIN_SPLIT:
            refs, names = list(self.suite.train), {}
        elif scope is FitScope.TEST_IMAGES:
            refs = list(self.test_refs)
            names = {r.fmt: [s.name for s in self.test_sets[r.fmt]] for r in refs}
        else:
            refs, names = [r for r in self.test_refs if r.fmt == fmt], {}
        if not all(self._builtin(r.fmt) for r in refs):
            return None
        preset = self.profile.synth_preset
        datasets = [{**SH.builtin_identity(r.fmt, preset), "split": r.split, "sequences": names.get(r.fmt),
                     "options": D.effective_options(r, self.data_options.get(r.fmt), self.environ)} for r in refs]
        limit = {"max_train_sequences": self.profile.max_train_sequences} if scope is FitScope.TRAIN_SPLIT else \
            {"max_frames": self.profile.max_frames}
        return SH.fit_data(scope.value, datasets, seq.name if seq is not None else None) | limit

    def _shipped_for(self, spec: MethodSpec, method: Method, config: Mapping[str, Any], scope: FitScope,
                     fmt: str | None = None, seq: Sequence | None = None) -> tuple[SH.Shipped | None, str | None]:
        """(the shipped weights of this row's fit, else None and why the row trains although
        weights for it are shipped, or None when none are)."""
        if not method.learns or config.get("checkpoint"):
            return None, None
        if self._shipped_index is None:
            self._shipped_index = SH.load_index()
        if self.retrain:   # said only of a row that has shipped fits
            shipped = any(s.manifest["row"] == spec.label and s.manifest["fit"]["scope"] == scope.value
                          for s in self._shipped_index)
            return None, "--retrain" if shipped else None
        fit = self._fit_data(scope, fmt, seq)
        if fit is not None:
            found = SH.find(self._shipped_index, SH.fit_key(spec.model, method.config(), self.seed, fit))
            if found is not None:
                return found, None
        return None, SH.why_not(self._shipped_index, spec.label, scope.value, method.config(), self.seed, fit)

    def _write_fit_record(self, work: Path, row: RowResult, method: Method, scope: FitScope,
                          fmt: str | None = None, seq: Sequence | None = None) -> None:
        """``work/fit.json``: what a fit that trained was trained with and on, from which its
        checkpoint can be shipped (:func:`sfmbench.runner.shipped.ship`)."""
        if row.config.get("checkpoint") or not work.is_dir():
            return
        write_json(work / SH.FIT_RECORD, {
            "suite": self.suite.name, "row": row.spec.label, "model": row.spec.model,
            "row_config": to_plain(row.config), "method_config": to_plain(method.config()), "seed": self.seed,
            "fit": self._fit_data(scope, fmt, seq), "threads": thread_count(),
            "checkpoint": str(getattr(method, "checkpoint_path", "") or "")})

    @staticmethod
    def _weights_note(method: Method, config: Mapping[str, Any], why: str | None) -> str | None:
        """The table's word on a learned row's weights that are not shipped ones: given, or
        trained here although shipped fits exist for the row (and why); None otherwise."""
        if not method.learns:
            return None
        if config.get("checkpoint"):
            return f"given weights ({config['checkpoint']})"
        if why == "--retrain":
            return "trained here (--retrain)"
        return f"trained here: {why}" if why else None

    # --- one row ------------------------------------------------------------------------
    def run_row(self, spec: MethodSpec) -> RowResult:
        row = RowResult(spec)
        try:
            return self._run_row(row)
        except OutputError:   # the output cannot be written: the run stops (finished entries are kept)
            raise
        except Exception as exc:  # noqa: BLE001 - a plugin's constructor, config() or capabilities must not take the run down
            row.status, row.error = STATUS_FAILED, _error_text(exc)
            if not isinstance(exc, SfmbenchError):
                self.log(f"[{self.suite.name}] {spec.label}: {row.error}\n{traceback.format_exc()}")
            return row

    def _run_row(self, row: RowResult) -> RowResult:
        spec = row.spec
        method = create_model(spec.model, **self._config(spec))
        code_version(method)  # pin the hash of the code just imported (see cache.code_version)
        cap = self.suite.task.capability
        if cap not in method.capabilities:
            have = ", ".join(sorted(c.value for c in method.capabilities)) or "nothing"
            row.status = STATUS_SKIPPED
            row.error = f"skipped because {spec.model} does not predict {cap.value} (it predicts {have})"
            return row
        if not spec.supervision:  # a model outside the preset: grant what it declares, name it in the row
            scale = default_protocol(self.suite.task, declared_scale(method, cap))
            row.spec = spec = replace(spec, supervision=frozenset(method.supervision), scale=scale)
        granted = spec.supervision
        scope = self.suite.fit_scope
        config = self._config(spec)
        if scope is not FitScope.PER_SEQUENCE:
            shipped, why = self._shipped_for(spec, method, config, scope)
            if shipped is not None:
                config = {**config, "checkpoint": str(shipped.path)}
                method = create_model(spec.model, **config)
            row.weights = shipped.origin if shipped is not None else self._weights_note(method, config, why)
        row.config = config
        row.checkpoint = _checkpoint_origin(config.get("checkpoint"))
        ident = self._row_identity(spec, method, granted, config)
        row.config_hash = stable_hash(ident)
        row.fit_hash = stable_hash({k: v for k, v in ident.items() if k not in ("suite", "task", "variant")})
        row.code = ident["code"]
        row.threads = ident.get("torch_threads")
        fit_ident = self._fit_identity(method, scope, config)
        notes: list[str] = []
        for ref in self.test_refs:
            for seq in self.test_sets[ref.fmt]:
                inputs = ref.inputs | spec.inputs   # what the dataset gives every row, and this row's grant
                entry = Entry(spec, ref.fmt, seq, inputs)
                seq_ident = {"dataset": ref.fmt, "fingerprint": self.fingerprints[ref.fmt], "sequence": seq.name,
                             "n_frames": len(seq.frames), "frames": _frame_names_hash(seq), "split": ref.split,
                             "inputs": inputs, "options": self.options[ref.fmt]}
                if fit_ident is not None and scope is FitScope.PER_SEQUENCE:
                    entry.shipped, why = self._shipped_for(spec, method, config, scope, ref.fmt, seq)
                    notes.append(entry.shipped.origin if entry.shipped is not None
                                 else self._weights_note(method, config, why))
                    fit_seq = {**fit_ident, "on": seq_ident,
                               "shipped": entry.shipped.manifest["key"] if entry.shipped is not None else None}
                else:
                    fit_seq = fit_ident
                entry.key = stable_hash({"row": ident, "seq": seq_ident, "fit": fit_seq}, 24)
                entry.loaded = self.store.load_intact(entry.key, len(seq.frames)) if self.read_cache else None
                entry.cached = entry.loaded is not None
                row.entries.append(entry)
        if notes:
            row.weights = "; ".join(dict.fromkeys(n for n in notes if n)) or None
        missing = [e for e in row.entries if not e.cached]
        if missing and self.deferred is not None:   # computed elsewhere (runner.parallel)
            self.deferred.append((row, method, granted, fit_ident, missing))
        elif missing:
            self._compute(row, method, granted, fit_ident, missing)
        return row   # its status once scored (collect): ok only when every frame was scored

    def fit_work(self, row: RowResult, fit_ident) -> Path | None:
        """The work folder of a row's one fit (train split, test images), None where it has none.
        Keyed without the suite: suites that train the same model on the same data share the fit."""
        if fit_ident is None or self.suite.fit_scope not in (FitScope.TRAIN_SPLIT, FitScope.TEST_IMAGES):
            return None
        return self.out / CACHE_DIRNAME / "fits" / stable_hash({"model": row.fit_hash, "fit": fit_ident}, 24)

    def _compute(self, row: RowResult, method: Method, granted, fit_ident, missing: list[Entry]) -> None:
        spec, scope = row.spec, self.suite.fit_scope
        fit_root = self.out / CACHE_DIRNAME / "fits"
        work = self.fit_work(row, fit_ident)
        if work is not None:
            if row.config.get("checkpoint"):   # the method loads it: it gets no training data
                train = []
            elif scope is FitScope.TRAIN_SPLIT:
                train = [D.training_view(s, granted) for s in self.train_sequences()]
            else:
                train = [D.training_view(s, granted) for seqs in self.test_sets.values() for s in seqs]
            t0 = time.perf_counter()
            try:
                _seed_everything(self.seed)
                self.log(f"[{self.suite.name}] loading {spec.label}'s checkpoint" if row.config.get("checkpoint")
                         else f"[{self.suite.name}] fitting {spec.label} on {len(train)} sequences")
                with unit_lock(self.out / CACHE_DIRNAME, work.name, self.log):   # one fit at a time, any client
                    method.fit(train, self._ctx(work))
                    self._write_fit_record(work, row, method, scope)
            except Exception as exc:  # noqa: BLE001 - a plugin must not take the run down
                _stop_on_output_failure(exc, work)
                msg = f"fit failed: {_error_text(exc)}"
                if kind_of(exc) is FailureKind.METHOD:
                    self.log(f"[{self.suite.name}] {spec.label}: {msg}\n{traceback.format_exc()}")
                else:
                    self.log(f"[{self.suite.name}] {spec.label}: {msg}")
                row.error, row.fit_kind = msg, kind_of(exc)
                for e in missing:
                    e.error, e.kind = msg, kind_of(exc)
                return
            row.fit_s = time.perf_counter() - t0
        bar = self._bar(missing, spec.label)
        for entry in bar:
            with unit_lock(self.out / CACHE_DIRNAME, entry.key, self.log):   # another client may compute it too
                loaded = self.store.load_intact(entry.key, len(entry.sequence.frames))
                if loaded is not None:   # it did, while this run waited for the lock
                    entry.loaded, entry.cached = loaded, True
                    continue
                self._compute_entry(row, method, granted, fit_ident, entry)

    def _compute_entry(self, row: RowResult, method: Method, granted, fit_ident, entry: Entry) -> None:
        """Fit (per-sequence scope), predict, validate and store one entry; a failure is the entry's."""
        spec, scope = row.spec, self.suite.fit_scope
        fit_root = self.out / CACHE_DIRNAME / "fits"
        t0 = time.perf_counter()
        try:
            m = method
            if fit_ident is not None and scope is FitScope.PER_SEQUENCE:
                config = row.config if entry.shipped is None else {**row.config, "checkpoint": str(entry.shipped.path)}
                m = create_model(spec.model, **config)  # a fresh model per sequence
                work = fit_root / stable_hash({"model": row.fit_hash, "entry": entry.key}, 24)
                _seed_everything(self.seed)
                m.fit([] if config.get("checkpoint") else [D.training_view(entry.sequence, granted)], self._ctx(work))
                self._write_fit_record(work, row, m, scope, entry.fmt, entry.sequence)
            _seed_everything(self.seed)
            preds = m.predict(D.prediction_view(entry.sequence, entry.inputs), self._ctx(None))
            preds = validate_predictions(spec.model, entry.sequence, preds, frozenset({self.suite.task.capability}),
                                         every_frame=getattr(m, "predicts_every_frame", False))
        except Exception as exc:  # noqa: BLE001
            _stop_on_output_failure(exc, self.out / CACHE_DIRNAME)
            entry.error, entry.kind = _error_text(exc), kind_of(exc)
            self.log(f"[{self.suite.name}] {spec.label} on {entry.sequence.name}: {entry.error}")
            return
        entry.timing_s = time.perf_counter() - t0
        checkpoint = next((str(p.info["checkpoint"]) for p in preds if "checkpoint" in p.info), None)
        meta = {"suite": self.suite.name, "model": spec.model, "variant": spec.variant, "dataset": entry.fmt,
                "sequence": entry.sequence.name, "predict_s": entry.timing_s, "fit_s": row.fit_s,
                "checkpoint": checkpoint, "row_config_hash": row.config_hash}
        try:
            self.store.save(entry.key, preds, meta)
        except OutputError:   # a full disk, a read-only cache: no other entry could be stored either
            raise
        except Exception as exc:  # noqa: BLE001 - what the method returned cannot be stored (its info)
            entry.error = f"could not cache the predictions: {_error_text(exc)}"
            entry.kind = FailureKind.METHOD
            self.log(f"[{self.suite.name}] {spec.label} on {entry.sequence.name}: {entry.error}")
            return

    def _bar(self, items: list, label: str):
        if not self.progress:
            return items
        from tqdm import tqdm

        return tqdm(items, desc=f"{self.suite.name}:{label}", unit="seq", leave=False, file=sys.stderr)

    # --- scoring and exports ------------------------------------------------------------
    def collect(self, rows: list[RowResult]) -> tuple[list[Record], dict]:
        s = self.suite.name
        records: list[Record] = [Record(s, "", "", "", "", "", R.SUITE_PROFILE, self.profile.name),
                                 Record(s, "", "", "", "", "", R.SUITE_SEED, str(self.seed))]
        for fmt, src in self.sources.items():
            records.append(Record(s, fmt, "", "", "", "", R.DATA_SOURCE, src.origin))
            records.append(Record(s, fmt, "", "", "", "", R.DATA_KIND, src.kind))
            # a resolved training dataset is loaded for its notes (metadata only) whether or not a fit
            # ran: a resumed run, its fits cached, must write the table of an uninterrupted one
            loaded = self.test_sets[fmt] if fmt in self.test_sets else \
                [q for q in self.train_sequences() if q.dataset == fmt or fmt in self._given]
            notes = D.data_notes(self.options.get(fmt, {}), loaded)
            if notes:
                records.append(Record(s, fmt, "", "", "", "", R.DATA_NOTE, "; ".join(notes)))
        for ref, reason in self.skipped_datasets:
            records.append(Record(s, ref.fmt, "", "", "", "", R.DATA_SKIPPED, reason))
        preds_by_entry: dict[tuple[str, str, str], list] = {}
        keys: dict[str, dict] = {}
        suite_dir = self.out / s
        if self.suite.task is Task.POSE:
            for seqs in self.test_sets.values():
                for seq in seqs:
                    write_ground_truth_trajectory(suite_dir / "trajectories" / GROUND_TRUTH_DIR, seq)
        for row in rows:
            spec = row.spec
            base = Record(s, "", spec.model, spec.variant, "", "", "", "")

            def meta(metric: str, value: str, base=base) -> None:
                records.append(replace(base, metric=metric, value=value))

            meta(R.SCALE, spec.scale.value)
            if spec.paper_key:
                meta(R.PAPER_KEY, spec.paper_key)
            meta(R.SUPERVISION, "+".join(sorted(x.value for x in spec.supervision)) or "none")
            if spec.inputs:
                meta(R.TEST_INPUTS, "+".join(sorted(spec.inputs)))
            if spec.note:
                meta(R.NOTE, spec.note)
            checkpoints = {row.checkpoint} if row.checkpoint else set()
            label_dir = spec.label.replace(":", "-")
            for sub in EXPORT_DIRS:  # this run's exports only: none left from an earlier run
                if label_dir != GROUND_TRUTH_DIR:
                    shutil.rmtree(suite_dir / sub / label_dir, ignore_errors=True)
            failures: list[Failure] = []
            for e in row.entries:
                expected = expected_frames(self.suite.task, e.sequence)
                row.frames_expected += len(expected)

                def fail(kind: FailureKind, message: str, e=e, expected=expected) -> None:
                    failures.append(Failure(kind, e.fmt, e.sequence.name, "", message, len(expected)))
                    records.append(Record(s, e.fmt, spec.model, spec.variant, e.sequence.name, "",
                                          RECORD_OF_KIND[kind], message))

                if e.error:
                    fail(e.kind or FailureKind.METHOD, e.error)
                    continue
                try:  # scored as read back from the cache, whether just computed or not (same dtypes)
                    preds, m = e.loaded if e.loaded is not None else self.store.load(e.key)
                except Exception as exc:  # noqa: BLE001 - an unreadable entry fails alone
                    fail(FailureKind.METHOD, f"cached predictions unreadable: {_error_text(exc)}")
                    continue
                if m.get("checkpoint"):
                    checkpoints.add(m["checkpoint"])
                e.timing_s = m.get("predict_s")
                preds_by_entry[(spec.label, e.fmt, e.sequence.name)] = preds
                try:
                    src = self.sources[e.fmt]
                    moving = moving_mask_for(src.root if src.kind == D.SOURCE_BUILTIN else None)
                    scored = score(self.suite, spec, e.fmt, e.sequence, preds, moving)
                except Exception as exc:  # noqa: BLE001 - a scoring error names the entry
                    kind = kind_of(exc)
                    fail(FailureKind.SCORING if kind is FailureKind.METHOD else kind,
                         f"scoring failed: {_error_text(exc)}")
                    self.log(f"[{s}] {spec.label} on {e.sequence.name}: {failures[-1].message}")
                    continue
                records += scored
                failed_frames = {r.frame for r in scored if r.frame and r.metric in KIND_OF_RECORD}
                for r in scored:   # frames not scored (data unreadable, no valid ground truth): named, counted
                    if r.frame and r.metric in KIND_OF_RECORD:
                        self.log(f"[{s}] {spec.label} on {e.sequence.name}/{r.frame}: {r.value}")
                        if r.frame in expected:   # (a frame the row is not scored on is only named)
                            failures.append(Failure(KIND_OF_RECORD[r.metric], e.fmt, e.sequence.name, r.frame,
                                                    str(r.value), 1))
                try:
                    self._export(row, e, preds, suite_dir, label_dir, keys, failed_frames, records)
                except DatasetError as exc:   # a frame decoded again for the exports is unreadable
                    records.append(Record(s, e.fmt, spec.model, spec.variant, e.sequence.name, "", R.NOTE,
                                          f"exports incomplete: {_error_text(exc)}"))
            if row.entries:
                row.frames_failed = sum(f.n_frames for f in failures)
                row.status, first = row_outcome(row.frames_expected, failures)
                row.error = row.error or first   # a fit's failure (every entry's) stays the row's error
                meta(R.FRAMES_EXPECTED, str(row.frames_expected))
                meta(R.FRAMES_FAILED, str(row.frames_failed))
            meta(R.STATUS, row.status)
            if row.error:
                meta(R.ERROR, row.error)
            if checkpoints:
                row.checkpoint = ",".join(sorted(checkpoints))
                meta(R.CHECKPOINT, row.checkpoint)
            if row.weights:
                meta(R.WEIGHTS, row.weights)
            for sub in EXPORT_DIRS:   # what --results NAME=<a row's folder> needs to read it back as this row
                if (suite_dir / sub / label_dir).is_dir() and label_dir != GROUND_TRUTH_DIR:
                    write_text(suite_dir / sub / label_dir / ROW_FILE, row_file_text(spec, s))
        return records, preds_by_entry

    def _export(self, row: RowResult, e: Entry, preds: list, suite_dir: Path, label_dir: str, keys: dict,
                failed_frames: set[str], records: list[Record]) -> None:
        """Trajectories, KITTI results, depth or masks of one scored entry (not of its failed frames)."""
        spec, s = row.spec, self.suite.name
        write_trajectory(suite_dir / "trajectories" / label_dir, e.sequence, e.sequence, preds)
        if self.suite.task is Task.POSE and e.fmt == "kitti_odometry":
            if write_kitti_results(suite_dir / KITTI_RESULTS_DIR / label_dir, e.sequence, preds) is None:
                records.append(Record(s, e.fmt, spec.model, spec.variant, e.sequence.name, "", R.NOTE,
                                      f"no {KITTI_RESULTS_DIR}/ file: a pair has no estimate, and the "
                                      "KITTI server needs every frame"))
        if self.suite.task in (Task.DEPTH, Task.MASKS, Task.FLOW):
            if e.fmt not in keys:
                keys[e.fmt] = frame_keys(self.test_sets[e.fmt])
            names = getattr(e.sequence.frames, "names", None) or [f.name for f in e.sequence.frames]
            skip = frozenset(i for i, n in enumerate(names) if n in failed_frames)
            if self.suite.task is Task.DEPTH:
                write_depth(suite_dir / "predictions" / label_dir / e.fmt, e.sequence, preds, keys[e.fmt], skip)
            elif self.suite.task is Task.FLOW:
                write_flow(suite_dir / "flow" / label_dir / e.fmt, preds, e.sequence.name, keys[e.fmt], skip)
            else:
                write_masks(suite_dir / "masks" / label_dir / e.fmt, preds, e.sequence.name, keys[e.fmt])

    # --- a suite's run -----------------------------------------------------------------
    def run_rows(self, specs: SequenceABC[MethodSpec]) -> list[RowResult]:
        """Every row in turn (planned only where ``deferred`` is set), timed."""
        rows = []
        for spec in specs:
            t0 = time.perf_counter()
            rows.append(self.run_row(spec))
            self.timings[f"row:{spec.label}_s"] = time.perf_counter() - t0
        return rows

    def finish(self, rows: list[RowResult]) -> SuiteRun:
        """Score the rows' entries (every one computed or failed by now) into the :class:`SuiteRun`."""
        t0 = time.perf_counter()
        records, preds = self.collect(rows)
        self.timings["score_s"] = time.perf_counter() - t0
        self.timings["total_s"] = time.perf_counter() - self.t_start
        return SuiteRun(self.suite, self.profile, self.out, self.seed, self.device, self.sources, self.fingerprints, rows,
                        records, self.timings, self.test_sets, preds, self.git_at_start, self.options,
                        [(ref.fmt, reason) for ref, reason in self.skipped_datasets])


def run_suite(suite: Suite, profile: Profile, *, out: str | Path, data_root: str | Path | None = None,
              seed: int = 0, device: str = "cpu", retrain: bool = False, models: SequenceABC[str] | None = None,
              progress: bool = True, environ: Mapping[str, str] | None = None,
              log: Callable[[str], None] | None = None,
              datasets: Mapping[str, SequenceABC[Sequence]] | None = None,
              data_options: Mapping[str, Mapping[str, Any]] | None = None,
              only_datasets: SequenceABC[str] | None = None, sequences: SequenceABC[str] | None = None,
              results: SequenceABC[MethodSpec] = (), confirm: ConfirmFn | None = None,
              weights: Mapping[str, str] | None = None) -> SuiteRun:
    """Run one suite into ``out`` (results cached under ``out/.cache``); no tables yet.

    ``datasets`` (format -> sequences) replaces data resolution for those formats (tests,
    notebooks); their fingerprint hashes the frames' content. ``data_options`` (format ->
    loader options) add to the suite's own (``--data-option``); ``only_datasets`` restricts the
    suite to some of its test datasets (``--datasets``: the others are listed as skipped);
    ``sequences`` picks its test sequences (``--sequences``, :func:`~sfmbench.runner.data.sequence_matches`),
    in place of the suite's own; ``results`` are rows read from files (``--results``,
    :func:`sfmbench.evaluate.results_rows.results_spec`), scored after the suite's rows.
    ``confirm`` answers a long fit's estimate (``FitContext.confirm``; the CLI's
    :class:`~sfmbench.longwork.Confirmation`); None lets every fit go on. ``weights`` (row label
    -> checkpoint, ``--weights``) gives rows the checkpoints they load instead of fitting; a row
    without one loads the weights shipped in the package when its configuration and data are
    theirs (:mod:`sfmbench.runner.shipped`), unless ``retrain``.

    The output is checked first (:func:`sfmbench.runner.output.output_session`: an ``out`` that
    cannot be written raises :class:`~sfmbench.errors.OutputError` before anything is computed)
    and cleared of the temporary files an interrupted run left. A write that fails later (a full
    disk) raises OutputError naming the file; the entries stored until then are kept.
    """
    log = log or (lambda msg: print(msg, file=sys.stderr))
    with output_session(out, [suite.name], log):   # before any data or model: the output can be written
        return _run_suite(suite, profile, out=out, data_root=data_root, seed=seed, device=device, retrain=retrain,
                          models=models, progress=progress, environ=environ, log=log, datasets=datasets,
                          data_options=data_options, only_datasets=only_datasets, sequences=sequences,
                          results=results, confirm=confirm, weights=weights)


def _run_suite(suite: Suite, profile: Profile, *, out, data_root, seed, device, retrain, models, progress, environ,
               log, datasets, data_options, only_datasets, sequences, results, confirm, weights) -> SuiteRun:
    runner, specs = prepare_suite(suite, profile, out=out, data_root=data_root, seed=seed, device=device,
                                  retrain=retrain, models=models, progress=progress, environ=environ, log=log,
                                  datasets=datasets, data_options=data_options, only_datasets=only_datasets,
                                  sequences=sequences, confirm=confirm, weights=weights)
    rows = runner.run_rows([*specs, *results])
    return runner.finish(rows)


def prepare_suite(suite: Suite, profile: Profile, *, out, data_root, seed, device, retrain, models, progress, environ,
                  log, datasets, data_options, only_datasets, sequences, confirm, weights,
                  threads: int | None = None) -> tuple[Runner, list[MethodSpec]]:
    """A suite's :class:`Runner` with its test data resolved (and checked), and the suite's rows
    (``models``); :meth:`Runner.run_rows` then :meth:`Runner.finish` give the :class:`SuiteRun`.
    ``runner.parallel`` plans the rows with ``runner.deferred`` set and computes them elsewhere."""
    from ..report.manifest import git_state

    git_at_start = git_state(output=out)
    t_start = time.perf_counter()
    runner = Runner(suite, profile, out=Path(out), data_root=data_root, seed=seed, device=device, retrain=retrain,
                    models=models, progress=progress, environ=environ, log=log, data_options=data_options,
                    only_datasets=only_datasets, sequences=sequences, confirm=confirm, weights=weights,
                    threads=threads)
    runner.git_at_start, runner.t_start = git_at_start, t_start
    runner.resolve(datasets)
    return runner, select_rows(suite, models)


__all__ = ["run_suite", "prepare_suite", "select_rows", "row_config", "SuiteRun", "RowResult", "Entry"]
