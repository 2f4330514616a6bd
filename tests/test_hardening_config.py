"""Configuration safety: invalid parameter values at run time are refused with a reason (through
the parameter services, as an operator's tool would set them), the site and metrology are fixed
at start-up, and metrology of the wrong site is refused at start-up (in process: CalibrationError;
as a process: non-zero exit naming the file)."""

import os
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from fps_coords import CalibrationError  # noqa: E402
from fps_coords.config import config_dir  # noqa: E402
from fps_coords.nodes.camera import CameraNode  # noqa: E402
from fps_coords.nodes.field import FieldNode  # noqa: E402
from fps_coords.nodes.guider import GuiderNode  # noqa: E402
from fps_coords.nodes.pointing import PointingNode  # noqa: E402
from fps_coords.nodes.robot import RobotNode  # noqa: E402
from fps_msgs_py.env import configure_ros_environment  # noqa: E402

LCO_METROLOGY = str(config_dir() / "lco")

#: (node class, parameter, invalid value) tried at run time through the parameter services.
INVALID = [
    (PointingNode, "rate_hz", 0.0), (PointingNode, "rate_hz", 1e6), (PointingNode, "dec", -91.0),
    (PointingNode, "ra", float("nan")), (PointingNode, "altitude_limit", 95.0), (PointingNode, "site", "LCO"),
    (PointingNode, "position_angle", float("inf")),
    (FieldNode, "scale_min", -1.0), (FieldNode, "scale_max", float("nan")), (FieldNode, "site", "LCO"),
    (FieldNode, "metrology", LCO_METROLOGY),
    (RobotNode, "park_alpha", 360.0), (RobotNode, "park_beta", -1.0), (RobotNode, "collision_mode", "maybe"),
    (RobotNode, "collision_buffer", 50.0), (RobotNode, "buffer_override_values", [1.0, -2.0]),
    (RobotNode, "gfa_edge_distance", 0.0), (RobotNode, "site", "LCO"),
    (GuiderNode, "min_stars", 0), (GuiderNode, "max_rms_mm", -0.1), (GuiderNode, "default_scale", -1.0),
    (GuiderNode, "max_step_ppm", float("nan")),
    (CameraNode, "true_scale", 2.0), (CameraNode, "seed", -3), (CameraNode, "noise_pix", -1.0),
]


@pytest.fixture(scope="module")
def suite():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    nodes = {cls: cls(context=ctx) for cls in {c for c, _, _ in INVALID}}
    client_node = rclpy.create_node("param_tool", context=ctx)
    for n in (*nodes.values(), client_node):
        ex.add_node(n)
    try:
        yield nodes, client_node, ex
    finally:
        ex.shutdown()
        for n in (*nodes.values(), client_node):
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _wait(ex, future, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not future.done() and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    assert future.done(), "parameter service did not answer"
    return future.result()


@pytest.mark.parametrize("cls,name,value", INVALID, ids=[f"{c.__name__}.{n}={v!r}" for c, n, v in INVALID])
def test_invalid_parameter_refused_with_reason(suite, cls, name, value):
    nodes, client_node, ex = suite
    node = nodes[cls]
    before = node.get_parameter(name).value
    client = AsyncParameterClient(client_node, node.get_fully_qualified_name())
    assert client.wait_for_services(timeout_sec=10.0)
    res = _wait(ex, client.set_parameters([Parameter(name, value=value)]))
    (r,) = res.results
    assert r.successful is False, f"{name}={value!r} was accepted"
    assert r.reason, "refused without a reason"
    assert name in r.reason or "read-only" in r.reason, r.reason
    assert node.get_parameter(name).value == before, "the refused value was applied"
    print(f"\n[config] {node.get_name()}.{name}={value!r}: refused: {r.reason}")


def test_wrong_site_metrology_refused_in_process():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        for cls in (FieldNode, RobotNode, GuiderNode, CameraNode):
            with pytest.raises(CalibrationError, match="LCO"):
                cls(context=ctx, parameter_overrides=[Parameter("site", value="APO"),
                                                      Parameter("metrology", value=LCO_METROLOGY)])
        ok = FieldNode(context=ctx, parameter_overrides=[Parameter("site", value="LCO"),
                                                         Parameter("metrology", value=LCO_METROLOGY)])
        assert ok.logic.inst.site.name == "LCO"
        ok.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize("node", ["field", "robot"])
def test_wrong_site_metrology_process_exits_non_zero(node):
    env = configure_ros_environment(dict(os.environ))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"
    cmd = [sys.executable, "-m", f"fps_coords.nodes.{node}", "--ros-args", "-p", "site:=APO",
           "-p", f"metrology:={LCO_METROLOGY}"]
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
    assert p.returncode != 0
    assert "CalibrationError" in p.stderr and "lco" in p.stderr and "expected 'APO'" in p.stderr, p.stderr[-2000:]
