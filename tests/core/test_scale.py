"""The scale vocabulary (sfmbench.scale): one definition of each enum, text converted with a
check that names the allowed values, the value (never the member's repr) in JSON and cache keys."""
from __future__ import annotations

import json

import pytest

from sfmbench import scale as S
from sfmbench.models.base import Method, declared_scale
from sfmbench.runner.cache import stable_hash, to_plain
from sfmbench.scale import Scale, ScaleProtocol, ScaleSource, coerce_member
from sfmbench.suites import MethodSpec, Task
from sfmbench.suites import ScaleProtocol as SuitesScaleProtocol
from sfmbench.suites.spec import default_protocol
from sfmbench.types import Capability


def test_each_enum_is_defined_once_and_the_suites_reexport_it():
    import sfmbench.baselines.scale as baseline_scale
    import sfmbench.suites.spec as spec

    assert SuitesScaleProtocol is ScaleProtocol and spec.ScaleProtocol is ScaleProtocol
    assert not hasattr(baseline_scale, "ScaleProtocol")   # the baselines' option is ScaleSource


@pytest.mark.parametrize("cls, text, member", [
    (Scale, "up_to_scale", Scale.UP_TO_SCALE), (Scale, "metric", Scale.METRIC),
    (ScaleSource, "depth_pnp", ScaleSource.DEPTH_PNP), (ScaleProtocol, "median-scaled", ScaleProtocol.MEDIAN),
    (ScaleProtocol, ScaleProtocol.SIM3, ScaleProtocol.SIM3)])
def test_coerce_takes_a_member_or_its_value(cls, text, member):
    assert cls.coerce(text, "here") is member


def test_coerce_refuses_other_text_and_names_every_allowed_value():
    with pytest.raises(ValueError) as err:
        Scale.coerce("median", "MyDepth.depth_scale")
    msg = str(err.value)
    assert msg.startswith("MyDepth.depth_scale: 'median' is not a Scale; expected one of ")
    assert all(repr(m.value) in msg for m in Scale)
    # a member of another scale enum with the same text is a mistake, not a synonym
    with pytest.raises(ValueError, match="is not a Scale"):
        Scale.coerce(ScaleSource.NONE, "x")
    with pytest.raises(ValueError, match="is not a ScaleProtocol"):
        ScaleProtocol.coerce(None, "x")
    with pytest.raises(TypeError):
        coerce_member(str, "metric", "x")


def test_members_serialise_as_their_value():
    assert json.dumps({"s": Scale.UNIT_NORM, "p": ScaleProtocol.GT_PAIR_NORM}) == \
        '{"s": "unit_norm", "p": "gt-scaled per pair"}'
    assert to_plain([ScaleSource.GT_NORM]) == ["gt_norm"]
    # a config holding the member hashes as the config holding its text: cache keys keep their value
    assert stable_hash({"scale": ScaleSource.DEPTH_PNP}) == stable_hash({"scale": "depth_pnp"})


def test_a_source_names_the_scale_of_the_poses_it_gives():
    assert ScaleSource.NONE.pose_scale(Scale.UNIT_NORM) is Scale.UNIT_NORM
    assert ScaleSource.NONE.pose_scale("reconstruction_units") is Scale.RECONSTRUCTION_UNITS
    assert ScaleSource.GT_NORM.pose_scale(Scale.UNIT_NORM) is Scale.GT_NORM_PER_PAIR
    assert ScaleSource.GT_SEQUENCE.pose_scale(Scale.RECONSTRUCTION_UNITS) is Scale.GT_SEQUENCE
    assert ScaleSource.DEPTH_PNP.pose_scale(Scale.UNIT_NORM) is Scale.METRIC
    with pytest.raises(ValueError, match="as_estimated"):
        ScaleSource.NONE.pose_scale("unit")


# --- a method's declared scale ---------------------------------------------------------------

def test_a_plugin_that_sets_text_gets_the_member():
    class OldPlugin(Method):   # as a plugin written before the enum (the README's example)
        depth_scale = "up_to_scale"
        pose_scale = "unit_norm"

        def predict(self, sequence, ctx):
            return []

    assert OldPlugin.depth_scale is Scale.UP_TO_SCALE and OldPlugin.pose_scale is Scale.UNIT_NORM
    m = OldPlugin()
    m.pose_scale = "metric"   # assigned on the instance (as the baselines do from their options)
    assert m.pose_scale is Scale.METRIC
    with pytest.raises(ValueError, match=r"OldPlugin\.depth_scale: 'cm' is not a Scale; expected one of 'metric'"):
        m.depth_scale = "cm"
    assert declared_scale(m, Capability.DEPTH) is Scale.UP_TO_SCALE
    assert declared_scale(m, Capability.MASKS) is Scale.NONE


def test_a_plugin_with_an_unknown_scale_is_refused_when_its_class_is_defined():
    with pytest.raises(ValueError, match=r"BadPlugin\.depth_scale: 'median' is not a Scale"):
        class BadPlugin(Method):
            depth_scale = "median"

            def predict(self, sequence, ctx):
                return []


def test_a_scale_given_by_a_property_is_converted_where_it_is_read():
    class Dynamic(Method):
        def __init__(self, which):
            self.which = which

        @property
        def depth_scale(self):
            return self.which

        def predict(self, sequence, ctx):
            return []

    assert declared_scale(Dynamic("up_to_scale"), Capability.DEPTH) is Scale.UP_TO_SCALE
    with pytest.raises(ValueError, match=r"Dynamic\.depth_scale: 'feet' is not a Scale"):
        declared_scale(Dynamic("feet"), Capability.DEPTH)
    with pytest.raises(TypeError):
        declared_scale(object(), Capability.DEPTH)


def test_every_builtin_baseline_declares_members():
    from sfmbench.baselines.floors import ConstDepth, IdentityPose
    from sfmbench.baselines.opencv_vo import OpenCVVO

    assert (ConstDepth.depth_scale, ConstDepth.pose_scale) == (Scale.METRIC, Scale.NONE)
    assert IdentityPose.pose_scale is Scale.METRIC
    vo = {src: OpenCVVO(scale=src) for src in ("none", "gt_norm", "depth_pnp")}
    assert [(v.pose_scale, v.depth_scale) for v in vo.values()] == [
        (Scale.UNIT_NORM, Scale.UP_TO_SCALE), (Scale.GT_NORM_PER_PAIR, Scale.UP_TO_SCALE),
        (Scale.METRIC, Scale.METRIC)]
    # the option's text in config() (and so in the cache key and the manifest) is unchanged
    assert [to_plain(v.config())["scale"] for v in vo.values()] == ["none", "gt_norm", "depth_pnp"]
    assert OpenCVVO(scale=ScaleSource.GT_NORM).cfg.scale is ScaleSource.GT_NORM
    with pytest.raises(ValueError, match=r"opencv_vo: scale: 'metric' is not a ScaleSource; expected one of 'none'"):
        OpenCVVO(scale="metric")
    with pytest.raises(ValueError, match="gt_sequence is COLMAP's"):
        OpenCVVO(scale="gt_sequence")


# --- a row's protocol ----------------------------------------------------------------------

@pytest.mark.parametrize("task, declared, expected", [
    (Task.DEPTH, Scale.METRIC, ScaleProtocol.METRIC), (Task.DEPTH, "up_to_scale", ScaleProtocol.MEDIAN),
    (Task.DEPTH, Scale.GT_SEQUENCE, ScaleProtocol.MEDIAN), (Task.POSE, Scale.METRIC, ScaleProtocol.METRIC),
    (Task.POSE, Scale.UNIT_NORM, ScaleProtocol.GT_PAIR_NORM), (Task.POSE, Scale.RECONSTRUCTION_UNITS,
                                                              ScaleProtocol.GT_PAIR_NORM),
    (Task.MASKS, Scale.NONE, ScaleProtocol.NOT_APPLICABLE), (Task.MASKS, Scale.METRIC, ScaleProtocol.NOT_APPLICABLE)])
def test_the_default_protocol_of_a_row_outside_the_presets(task, declared, expected):
    assert default_protocol(task, declared) is expected


def test_default_protocol_checks_its_inputs():
    with pytest.raises(TypeError):
        default_protocol("depth", Scale.METRIC)
    with pytest.raises(ValueError, match="is not a Scale"):
        default_protocol(Task.DEPTH, "median-scaled")


def test_a_row_given_its_protocol_as_text_holds_the_member():
    assert MethodSpec("m", scale="median-scaled").scale is ScaleProtocol.MEDIAN
    with pytest.raises(ValueError, match=r"row 'm:v': scale: 'median' is not a ScaleProtocol; expected one of "
                                         r"'metric', 'scale-invariant', 'median-scaled'"):
        MethodSpec("m", "v", scale="median")


def test_the_vocabulary_is_three_enums():
    enums = sorted(n for n, v in vars(S).items() if isinstance(v, type) and issubclass(v, S.enum.Enum)
                   and v.__module__ == S.__name__)
    assert enums == ["Scale", "ScaleProtocol", "ScaleSource"]
