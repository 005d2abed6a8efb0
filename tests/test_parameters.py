"""ilc_topics.parameters: descriptors, int-for-double, ranges, unknown names, run-time changes (real rclpy nodes)."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
import rclpy
from ilc_topics.parameters import Param, ParameterError, declare
from rclpy.node import Node
from rclpy.parameter import Parameter

SPECS = [Param("max_input", math.inf, "feedforward bound", unit="V", minimum=0.0),
         Param("count", 3, "trials", minimum=0, maximum=10),
         Param("limit", math.nan, "input limit", allow_nan=True),
         Param("period", 1.0, "trial period", unit="s", above=0.0),
         Param("mode", "fast", "mode", choices=("fast", "slow")),
         Param("gain", 0.5, "gain", minimum=0.0, maximum=2.0, read_only=False)]


@pytest.fixture
def context(ros_env, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", ros_env["ROS_DOMAIN_ID"])
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()


def node_with(context, **overrides):
    return Node("paramtest", context=context,
                parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


def test_defaults_and_descriptors(context):
    node = node_with(context)
    values = declare(node, SPECS)
    assert values["max_input"] == math.inf and math.isnan(values["limit"]) and values["count"] == 3
    d = node.describe_parameter("count")
    assert d.read_only and d.integer_range[0].from_value == 0 and d.integer_range[0].to_value == 10
    assert node.describe_parameter("max_input").description == "feedforward bound [V]"
    assert not node.describe_parameter("gain").read_only
    node.destroy_node()


def test_integer_accepted_for_double(context):
    node = node_with(context, max_input=5, period=2)
    values = declare(node, SPECS)
    assert values["max_input"] == 5.0 and isinstance(values["max_input"], float)
    assert node.get_parameter("max_input").type_ == Parameter.Type.DOUBLE
    node.destroy_node()


@pytest.mark.parametrize("overrides, message", [
    ({"max_input": "abc"}, "parameter max_input: expected a double, got str 'abc'"),
    ({"count": 1.5}, "parameter count: expected an integer, got float 1.5"),
    ({"count": 11}, "parameter count: 11 is out of range (>= 0, <= 10)"),
    ({"max_input": -1.0}, "parameter max_input: -1.0 is out of range (>= 0)"),
    ({"max_input": math.nan}, "parameter max_input: NaN is not allowed"),
    ({"period": 0.0}, "parameter period: 0.0 is out of range (> 0)"),
    ({"mode": "medium"}, "parameter mode: 'medium' is not one of 'fast', 'slow'"),
    ({"modle": "x"}, "unknown parameter modle for node paramtest"),
])
def test_bad_values_are_one_line_errors(context, overrides, message):
    node = node_with(context, **overrides)
    with pytest.raises(ParameterError) as err:
        declare(node, SPECS)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)
    node.destroy_node()


def test_run_time_changes_applied_or_refused(context):
    node = node_with(context)
    applied = []
    declare(node, SPECS, on_change={"gain": lambda v: applied.append(v) or (None if v < 1.5 else "too large")})
    assert node.set_parameters([Parameter("gain", value=1.0)])[0].successful and applied == [1.0]
    result = node.set_parameters([Parameter("gain", value=1.8)])[0]
    assert not result.successful and "too large" in result.reason
    assert not node.set_parameters([Parameter("gain", value=3.0)])[0].successful  # out of range
    assert not node.set_parameters([Parameter("max_input", value=1.0)])[0].successful  # read-only
    assert node.get_parameter("gain").value == 1.0
    node.destroy_node()


def test_unparsable_ros_args_is_one_line(ros_env):
    code = "import sys; from ilc_topics.parameters import init_or_exit; init_or_exit('prog', sys.argv)"
    out = subprocess.run([sys.executable, "-c", code, "--ros-args", "-p", 'law_options:={"x":1}'],
                         env=ros_env, capture_output=True, text=True, timeout=30)
    assert out.returncode == 2
    ours = [line for line in out.stderr.splitlines() if line.startswith("prog:")]
    assert len(ours) == 1 and "law_options" in ours[0] and "Traceback" not in out.stderr
