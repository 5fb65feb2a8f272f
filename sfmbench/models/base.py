"""The interface every method implements, first-party or plugin.

A method is created by a factory registered in the ``sfmbench.models`` entry-point group::

    [project.entry-points."sfmbench.models"]
    my_model = "my_package.module:MyModel"   # MyModel(**config) -> Method

and answers only what its ``capabilities`` declare. The harness calls ``fit`` once with the
training sequences (learned methods train, floors take statistics, classical methods
ignore it), then ``predict`` once per test sequence.

A fit that trains for long measures its first steps and passes the estimate to
``ctx.confirm`` (:func:`sfmbench.longwork.check_estimate` prints it and asks): where the answer
is no it stops by raising :class:`~sfmbench.longwork.RunDeclined`. A method that never calls
``ctx.confirm`` works as before.
"""
from __future__ import annotations

import abc
from collections.abc import Callable, Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from typing import Any

from ..longwork import StepEstimate
from ..scale import Scale
from ..types import Capability, Prediction, Sequence, Supervision

ProgressFn = Callable[[str], None]
#: The attributes that declare the :class:`~sfmbench.scale.Scale` of a method's outputs.
SCALE_ATTRIBUTES = ("pose_scale", "depth_scale")
#: ``ctx.confirm(estimate) -> bool``: whether a fit goes on after measuring its first steps.
ConfirmFn = Callable[[StepEstimate], bool]


@dataclass(frozen=True)
class FitContext:
    """What the harness passes to ``fit``/``predict``: seed, torch device string, work folder.

    ``confirm``: the harness's answer to a long fit's :class:`~sfmbench.longwork.StepEstimate`
    (True: go on); None: go on without asking (library use).
    """

    seed: int = 0
    device: str = "cpu"
    work_dir: str | None = None
    profile: str = "default"
    log: ProgressFn | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    confirm: ConfirmFn | None = None


class Method(abc.ABC):
    """Base class for methods. Subclasses set ``name``, ``capabilities`` and ``supervision``.

    ``pose_scale`` and ``depth_scale`` declare the :class:`~sfmbench.scale.Scale` of the pose
    and depth outputs. A subclass may set them as members (``Scale.UP_TO_SCALE``) or as their
    string values (``"up_to_scale"``, as plugins written before the enum do): either way the
    attribute holds the member, converted when the class is defined or the attribute is
    assigned; an unknown value is a ``ValueError`` naming the class, the attribute and the
    allowed values.
    """

    name: str = "method"
    capabilities: frozenset[Capability] = frozenset()
    supervision: frozenset[Supervision] = frozenset({Supervision.NONE})
    #: The scale of the pose outputs and of the depth outputs (:class:`~sfmbench.scale.Scale`).
    pose_scale: Scale = Scale.METRIC
    depth_scale: Scale = Scale.METRIC
    #: True when ``fit`` learns from the training split.
    learns: bool = False
    #: True when an answer missing for a frame the suite scores is an error, not a gap (rows read
    #: from files: the frame's file is missing); the harness checks it against the ground truth.
    predicts_every_frame: bool = False
    #: Whether the predictions depend on the CPU thread count (torch's reductions split over
    #: threads), so that it is part of their cache key: None (default) = as ``learns``.
    threads_change_results: bool | None = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Convert the ``pose_scale`` / ``depth_scale`` a subclass sets in its body (a member or
        its text) to the :class:`~sfmbench.scale.Scale` member; an unknown one is a ValueError."""
        super().__init_subclass__(**kwargs)
        for attr in SCALE_ATTRIBUTES:
            if attr not in cls.__dict__:
                continue
            value = cls.__dict__[attr]
            # a property or other descriptor is converted where it is read (declared_scale)
            if not hasattr(value, "__get__"):
                setattr(cls, attr, Scale.coerce(value, f"{cls.__qualname__}.{attr}"))

    def __setattr__(self, name: str, value: Any) -> None:
        """Assign as usual; ``pose_scale`` / ``depth_scale`` are converted to a Scale member first."""
        if name in SCALE_ATTRIBUTES:
            value = Scale.coerce(value, f"{type(self).__qualname__}.{name}")
        super().__setattr__(name, value)

    def config(self) -> dict[str, Any]:
        """Everything that determines this method's outputs (hashed into the result cache key)."""
        return {"name": self.name}

    def fit(self, train: SequenceABC[Sequence], ctx: FitContext) -> None:  # noqa: B027 - optional hook
        """Learn from training sequences; the default does nothing."""

    @abc.abstractmethod
    def predict(self, sequence: Sequence, ctx: FitContext) -> list[Prediction]:
        """One ``Prediction`` per frame of ``sequence`` (``len(result) == len(sequence)``).

        Prediction ``i`` holds the depth of frame i and the pair (i, i+1): ``cam1_from_cam0``,
        masks and flow; these are None for the last frame.
        """


def declared_scale(method: Method, capability: Capability) -> Scale:
    """The :class:`~sfmbench.scale.Scale` ``method`` declares for the output of ``capability``:
    ``depth_scale`` for depth, ``pose_scale`` for pose; ``Scale.NONE`` for the outputs that
    have no scale (masks, flow). A value set as text (a property's) is converted here."""
    if not isinstance(method, Method):
        raise TypeError(f"declared_scale: expected a Method, got {type(method).__name__}")
    if not isinstance(capability, Capability):
        raise TypeError(f"declared_scale: capability must be a Capability, got {capability!r}")
    attr = {Capability.DEPTH: "depth_scale", Capability.POSE: "pose_scale"}.get(capability)
    if attr is None:
        return Scale.NONE
    return Scale.coerce(getattr(method, attr), f"{type(method).__qualname__}.{attr}")
