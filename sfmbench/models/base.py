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
from ..types import Capability, Prediction, Sequence, Supervision

ProgressFn = Callable[[str], None]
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
    """Base class for methods. Subclasses set ``name``, ``capabilities`` and ``supervision``."""

    name: str = "method"
    capabilities: frozenset[Capability] = frozenset()
    supervision: frozenset[Supervision] = frozenset({Supervision.NONE})
    #: How pose outputs are scaled ("metric", "unit_norm", ...) and depth ("metric", "up_to_scale").
    pose_scale: str = "metric"
    depth_scale: str = "metric"
    #: True when ``fit`` learns from the training split.
    learns: bool = False
    #: True when an answer missing for a frame the suite scores is an error, not a gap (rows read
    #: from files: the frame's file is missing); the harness checks it against the ground truth.
    predicts_every_frame: bool = False
    #: Whether the predictions depend on the CPU thread count (torch's reductions split over
    #: threads), so that it is part of their cache key: None (default) = as ``learns``.
    threads_change_results: bool | None = None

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
