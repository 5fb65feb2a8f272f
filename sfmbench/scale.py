"""The scale vocabulary of sfmbench, defined once: every scale a method, a baseline or a suite
names is a member of one of the three enums below, and nowhere a free string.

A monocular estimate has no metric scale of its own, so three questions come up, each with
its own enum:

* :class:`Scale`: what scale an estimate *has*, as a method declares it for its outputs
  (``Method.depth_scale``, ``Method.pose_scale``): metres, up to one factor, unit-norm pair
  translations, ...
* :class:`ScaleSource`: where a classical monocular baseline takes a metric scale from, its
  ``scale`` option (``opencv_vo``, ``colmap``); each source says which :class:`Scale` the
  baseline's poses then have (:meth:`ScaleSource.pose_scale`).
* :class:`ScaleProtocol`: how a table row *fixes* the scale before it is scored (the suites'
  ``MethodSpec.scale``): as predicted, median-scaled per image, ground-truth norm per pair,
  Sim(3)-aligned, ...

Data flow: a method declares a :class:`Scale`; a suite's row states its :class:`ScaleProtocol`
(for a model outside the presets the runner derives it from the declared :class:`Scale`, see
:func:`sfmbench.suites.spec.default_protocol`); scoring (:mod:`sfmbench.runner.scoring`) applies the
protocol and the table names it in the row.

All three are ``str`` enums: JSON files (result cache, manifest, ``sfmbench_row.json``) and the
tables hold a member's value, and ``member == value`` holds. Code that receives a scale as
text (a plugin's class attribute, a baseline's keyword option) converts it with ``coerce``,
which names the allowed values when the text is none of them.
"""
from __future__ import annotations

import enum
from typing import TypeVar

E = TypeVar("E", bound=enum.Enum)


def coerce_member(cls: type[E], value: object, where: str) -> E:
    """``value`` as a member of the enum ``cls``: a member is returned as it is, a string is
    looked up by value; anything else, or an unknown string, is a ``ValueError`` that names
    ``where`` (e.g. ``"MyDepth.depth_scale"``) and every allowed value."""
    if not isinstance(cls, type) or not issubclass(cls, enum.Enum):
        raise TypeError(f"coerce_member needs an Enum class, got {cls!r}")
    if isinstance(value, cls):
        return value
    if isinstance(value, str) and not isinstance(value, enum.Enum):
        try:
            return cls(value)
        except ValueError:
            pass
    allowed = ", ".join(repr(m.value) for m in cls)
    raise ValueError(f"{where}: {value!r} is not a {cls.__name__}; expected one of {allowed}")


class Scale(str, enum.Enum):
    """What scale an estimate has (``Method.depth_scale`` / ``Method.pose_scale``)."""

    #: Metres, from what the method is given: a stereo rig's baseline, a depth sensor, metric
    #: training depth.
    METRIC = "metric"
    #: One unknown factor per image or per sequence (monocular depth, a self-supervised pose).
    UP_TO_SCALE = "up_to_scale"
    #: Pose: every pair's translation has length 1 (two-view monocular VO).
    UNIT_NORM = "unit_norm"
    #: Pose: the arbitrary unit of one SfM reconstruction per sequence.
    RECONSTRUCTION_UNITS = "reconstruction_units"
    #: Pose: each pair's translation rescaled to the ground-truth norm of that pair (ground
    #: truth used at test time).
    GT_NORM_PER_PAIR = "gt_norm_per_pair"
    #: One factor per sequence from the ground-truth pair norms (ground truth used at test time).
    GT_SEQUENCE = "gt_sequence"
    #: The method does not output this quantity.
    NONE = "none"

    @classmethod
    def coerce(cls, value: object, where: str) -> Scale:
        """``value`` (a member or its string value) as a :class:`Scale`; ``where`` names the
        attribute or option in the error, which lists the allowed values."""
        return coerce_member(cls, value, where)


class ScaleSource(str, enum.Enum):
    """Where a monocular baseline takes a metric scale from (its ``scale`` option)."""

    #: Nowhere: the scale as estimated (unit-norm VO translations, COLMAP's reconstruction unit).
    NONE = "none"
    #: Each pair's translation to its ground-truth norm (the usual "GT-scaled per pair").
    GT_NORM = "gt_norm"
    #: One factor per sequence: the sum of ground-truth pair norms over the sum of predicted ones.
    GT_SEQUENCE = "gt_sequence"
    #: A depth image of the first frame of each pair (RGB-D VO: PnP on back-projected matches).
    DEPTH_PNP = "depth_pnp"

    @classmethod
    def coerce(cls, value: object, where: str) -> ScaleSource:
        """``value`` (a member or its string value) as a :class:`ScaleSource`; ``where`` names
        the option in the error, which lists the allowed values."""
        return coerce_member(cls, value, where)

    def pose_scale(self, as_estimated: Scale) -> Scale:
        """The :class:`Scale` of a baseline's poses under this source; ``as_estimated`` is the
        scale they have with :attr:`NONE` (``Scale.UNIT_NORM`` for VO)."""
        as_estimated = Scale.coerce(as_estimated, "ScaleSource.pose_scale(as_estimated)")
        return {ScaleSource.NONE: as_estimated, ScaleSource.GT_NORM: Scale.GT_NORM_PER_PAIR,
                ScaleSource.GT_SEQUENCE: Scale.GT_SEQUENCE, ScaleSource.DEPTH_PNP: Scale.METRIC}[self]


class ScaleProtocol(str, enum.Enum):
    """How a table row fixes an estimate's scale before scoring; every table row names one."""

    METRIC = "metric"                    # as predicted, no rescaling
    SCALE_INVARIANT = "scale-invariant"  # the metric itself ignores a global scale (SI log RMSE)
    MEDIAN = "median-scaled"             # depth: per-image median(gt) / median(pred)
    GT_PAIR_NORM = "gt-scaled per pair"  # pose: translation rescaled to the ground-truth norm per pair
    SIM3 = "sim3-aligned"                # trajectory: Umeyama Sim(3) alignment
    NOT_APPLICABLE = "n/a"               # masks: no scale

    @classmethod
    def coerce(cls, value: object, where: str) -> ScaleProtocol:
        """``value`` (a member or its string value) as a :class:`ScaleProtocol`; ``where`` names
        the field in the error, which lists the allowed values."""
        return coerce_member(cls, value, where)
