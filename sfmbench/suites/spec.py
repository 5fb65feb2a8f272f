"""The shape of a suite preset: plain frozen data, Enums for every protocol option.

A suite says *what* is scored (datasets and splits, methods with the supervision each row
is granted, metrics, protocol) and *what the paper printed*; the runner (``sfmbench.runner``)
says *how*. Nothing here imports numpy, torch or a loader.
"""
from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from ..metrics.depth import KITTI_MAX_DEPTH_M, KITTI_MIN_DEPTH_M, Crop
from ..scale import Scale, ScaleProtocol
from ..types import Capability, Supervision


def frozen_map(mapping: Mapping[Any, Any] | None = None) -> Mapping[Any, Any]:
    """A read-only mapping (presets must not be mutated by the code that reads them)."""
    return MappingProxyType(dict(mapping or {}))


class Task(str, enum.Enum):
    """What a suite scores; each needs one method capability."""

    DEPTH = "depth"
    POSE = "pose"
    MASKS = "masks"
    FLOW = "flow"

    @property
    def capability(self) -> Capability:
        return {Task.DEPTH: Capability.DEPTH, Task.POSE: Capability.POSE, Task.MASKS: Capability.MASKS,
                Task.FLOW: Capability.FLOW}[self]


class FitScope(str, enum.Enum):
    """What a learning method is fitted on."""

    TRAIN_SPLIT = "train_split"          # once, on the suite's training datasets (KITTI raw)
    PER_SEQUENCE = "per_sequence"        # on each test sequence itself, then predict it (the paper's TUM protocol)
    TEST_IMAGES = "test_images"          # once, on the test sequences' images, labels stripped (self-supervised MoSeg)


class Association(str, enum.Enum):
    """Timestamp association for relative pose error (see sfmbench.metrics.pose)."""

    TUM = "tum"
    EVO = "evo"


@dataclass(frozen=True)
class DataRef:
    """One dataset as a suite uses it.

    ``fmt`` is a loader format (``sfmbench.data.FORMATS``); ``split`` names a split file the
    dataset ships (``<root>/splits/<split>.txt`` on the built-in data) or None for all of it;
    ``label`` is the column heading of the paper's table; ``sequences`` restricts to named
    sequences on real data (substring match, the paper's freiburg1 rooms), empty = all;
    ``inputs`` names the ground-truth-like fields a method may read at test time because the
    sensor gives them (TUM's Kinect depth); ``options`` go to ``load_dataset``.
    """

    fmt: str
    label: str
    split: str | None = None
    sequences: tuple[str, ...] = ()
    inputs: frozenset[str] = frozenset()
    options: Mapping[str, Any] = field(default_factory=frozen_map)


#: What a row or a dataset may grant a method at test time (``sfmbench.runner.data.prediction_view``):
#: ``stereo`` = the right frames and the baseline; the others keep that ground-truth field of the frames.
TEST_TIME_INPUTS = ("stereo", "depth", "world_from_cam", "flow", "instance_mask")


@dataclass(frozen=True)
class MethodSpec:
    """One row of a table: a registered model, its configuration and what the row is granted.

    ``variant`` names the row (and the paper row it sits beside, via ``paper_key``);
    ``supervision`` is what the harness leaves in the training data (everything else is
    stripped); ``scale`` is the scale protocol applied before scoring; ``note`` says what the
    row used beyond the paper's setting (a warm-up, shipped checkpoints...); ``inputs`` are
    test-time inputs granted to this row on top of its datasets' ``DataRef.inputs``
    (``"stereo"``: the right image and the baseline, for a stereo matcher; names from
    :data:`TEST_TIME_INPUTS`); the table names them in the row.
    """

    model: str
    variant: str = ""
    config: Mapping[str, Any] = field(default_factory=frozen_map)
    supervision: frozenset[Supervision] = frozenset({Supervision.NONE})
    scale: ScaleProtocol = ScaleProtocol.METRIC
    paper_key: str | None = None
    note: str = ""
    #: Extra configuration per profile name (e.g. fewer training steps for a per-sequence fit).
    profile_config: Mapping[str, Mapping[str, Any]] = field(default_factory=frozen_map)
    inputs: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        # a scale given as its text ("median-scaled") becomes the member; an unknown one is refused
        object.__setattr__(self, "scale", ScaleProtocol.coerce(self.scale, f"row {self.label!r}: scale"))
        unknown = sorted(set(self.inputs) - set(TEST_TIME_INPUTS))
        if unknown:
            raise ValueError(f"row {self.label!r}: unknown test-time inputs {', '.join(unknown)}; "
                             f"expected some of {', '.join(TEST_TIME_INPUTS)}")

    @property
    def label(self) -> str:
        """Unique row name within a suite: ``model`` or ``model:variant``."""
        return f"{self.model}:{self.variant}" if self.variant else self.model


@dataclass(frozen=True)
class DepthProtocol:
    """Depth scoring options, turned into a ``sfmbench.metrics.depth.DepthProtocol`` per row.

    The caps and the crop are the suite's; the scaling is the row's ``MethodSpec.scale``
    (``MEDIAN`` for up-to-scale rows, none for metric ones); ``clamp_prediction`` clips the
    scaled prediction to the caps as monodepth2 does.
    """

    min_depth: float = KITTI_MIN_DEPTH_M
    max_depth: float = KITTI_MAX_DEPTH_M
    crop: Crop = Crop.NONE
    clamp_prediction: bool = True


@dataclass(frozen=True)
class PoseProtocol:
    """Relative pose error options passed to sfmbench.metrics.pose. ``association`` names the
    tool whose per-pair error form the harness reproduces: ``EVO`` evo's and Sturm et al.'s
    published ``E = A^-1 B`` (the presets), ``TUM`` the benchmark script ``evaluate_rpe.py``'s
    ``E = B A^-1``; see ``sfmbench.runner.scoring.score_pose``."""

    delta: int = 1
    association: Association = Association.EVO
    kitti_devkit: bool = False


@dataclass(frozen=True)
class MaskProtocol:
    """MoSeg best-match IoU options passed to sfmbench.metrics.segmentation (the 2K proposals
    are always the K thresholded masks and their complements)."""

    threshold: float = 0.5


@dataclass(frozen=True)
class PaperValue:
    """A number the paper printed, with where it is printed."""

    value: float | None
    source: str
    note: str = ""


#: The scale protocols a row of each task can take (a pose protocol means nothing to a depth map).
TASK_SCALES: dict[Task, tuple[ScaleProtocol, ...]] = {
    Task.DEPTH: (ScaleProtocol.METRIC, ScaleProtocol.MEDIAN, ScaleProtocol.SCALE_INVARIANT),
    Task.POSE: (ScaleProtocol.METRIC, ScaleProtocol.GT_PAIR_NORM, ScaleProtocol.SIM3),
    Task.MASKS: (ScaleProtocol.NOT_APPLICABLE,),
    Task.FLOW: (ScaleProtocol.NOT_APPLICABLE,),
}


def default_protocol(task: Task, declared: Scale) -> ScaleProtocol:
    """The scale protocol of a row that names none (a model outside the presets, ``--models``),
    from the :class:`~sfmbench.scale.Scale` its method declares for the task's output
    (``declared``, a member or its value): masks have no scale; a metric estimate is scored as
    predicted; any other depth is median-scaled per image, any other pose rescaled to the
    ground-truth norm per pair (the one protocol that also fixes unit-norm pair translations);
    optical flow is in pixels, which have no scale to fix."""
    if not isinstance(task, Task):
        raise TypeError(f"default_protocol: task must be a Task, got {task!r}")
    declared = Scale.coerce(declared, f"default_protocol({task.value}): declared")
    if task in (Task.MASKS, Task.FLOW):
        return ScaleProtocol.NOT_APPLICABLE
    if declared is Scale.METRIC:
        return ScaleProtocol.METRIC
    return ScaleProtocol.MEDIAN if task is Task.DEPTH else ScaleProtocol.GT_PAIR_NORM


#: How a table cell aggregates records: the mean over frame records, one sequence-level record,
#: or pooled counts (``sum(numerator) / sum(denominator) * ratio_scale`` over the frames).
AGGREGATES = ("mean", "value", "pooled")


@dataclass(frozen=True)
class TableColumn:
    """A metric shown in the table: long-form metric name, heading, how frames aggregate.

    ``aggregate="pooled"`` needs ``ratio_of`` = (numerator metric, denominator metric): the cell
    is ``ratio_scale * sum(numerator) / sum(denominator)`` over every frame of the dataset (as
    the KITTI devkit pools outlier counts), not the mean of the per-frame ``metric`` records.
    ``legend`` is a sentence the table's footer carries when the column is shown.
    """

    metric: str
    heading: str
    aggregate: str = "mean"
    lower_is_better: bool = True
    ratio_of: tuple[str, str] | None = None
    ratio_scale: float = 1.0
    legend: str = ""

    def __post_init__(self) -> None:
        if self.aggregate not in AGGREGATES:
            raise ValueError(f"column {self.metric!r}: aggregate must be one of {', '.join(AGGREGATES)}, "
                             f"got {self.aggregate!r}")
        if (self.aggregate == "pooled") != (self.ratio_of is not None):
            raise ValueError(f"column {self.metric!r}: ratio_of (numerator, denominator) goes with "
                             "aggregate='pooled' and only with it")


@dataclass(frozen=True)
class Suite:
    """A benchmark preset (plain data)."""

    name: str
    title: str
    task: Task
    test: tuple[DataRef, ...]
    methods: tuple[MethodSpec, ...]
    columns: tuple[TableColumn, ...]
    train: tuple[DataRef, ...] = ()
    fit_scope: FitScope = FitScope.TRAIN_SPLIT
    depth: DepthProtocol = DepthProtocol()
    pose: PoseProtocol = PoseProtocol()
    masks: MaskProtocol = MaskProtocol()
    #: paper numbers: (paper_key, dataset label or paper sequence, metric) -> PaperValue
    paper: Mapping[tuple[str, str, str], PaperValue] = field(default_factory=frozen_map)
    paper_note: str = ""
    #: The paper's per-sequence columns (``per_sequence_columns``): a sequence column takes the
    #: paper values of the key its name is or ends with after an underscore (``"desk"`` for
    #: ``rgbd_dataset_freiburg1_desk``, not for ``..._desk2``; the built-in ``..._synth_desk`` too).
    paper_sequences: tuple[str, ...] = ()
    #: Paper rows that no method of the preset produces (paper_key -> what they are): shown with
    #: the paper's numbers alone, until a row with that paper key (``--results KEY=DIR``) is run.
    paper_rows: Mapping[str, str] = field(default_factory=frozen_map)
    #: Test-time sequences per dataset are grouped in the table (True) or shown one by one.
    per_sequence_columns: bool = False

    def __post_init__(self) -> None:
        allowed = TASK_SCALES[self.task]
        wrong = [f"{m.label} ({m.scale.value})" for m in self.methods if m.scale not in allowed]
        if wrong:
            raise ValueError(f"suite {self.name!r} scores {self.task.value}, whose rows take the scale protocols "
                             f"{', '.join(s.value for s in allowed)}; not {', '.join(wrong)}")

    def paper_column(self, heading: str) -> str:
        """The paper's key for a table column heading (a dataset label, or a sequence name
        mapped through :attr:`paper_sequences`)."""
        for key in sorted(self.paper_sequences, key=len, reverse=True):
            if heading == key or heading.endswith("_" + key):
                return key
        return heading

    def method(self, label: str) -> MethodSpec:
        for spec in self.methods:
            if spec.label == label or spec.model == label:
                return spec
        raise KeyError(label)


@dataclass(frozen=True)
class Profile:
    """How big a run is: built-in data preset, per-method options, sequence limits.

    ``synth_preset`` is the generator preset used when no real root is given;
    ``max_test_sequences`` / ``max_frames`` trim every test dataset (None = all);
    ``method_options`` go into every method's FitContext.options (e.g. training steps).
    """

    name: str
    description: str
    synth_preset: str
    max_test_sequences: int | None = None
    max_train_sequences: int | None = None
    max_frames: int | None = None
    figures: int = 2
    method_options: Mapping[str, Any] = field(default_factory=frozen_map)
