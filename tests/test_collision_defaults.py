"""The collision defaults (buffers, GFA collision segment, fallback pose) are defined once, in the
library (fps_coords.collision.COLLISION_DEFAULTS), and shared by the robot node (logic.ROBOT_DEFAULTS,
its declared parameters) and the design generator (design.default_collision_model); the robot
node's YAML does not restate them differently."""

import os

import numpy as np
import pytest
import yaml

from fps_coords import CollisionModel, Instrument
from fps_coords.collision import COLLISION_DEFAULTS, FIDUCIAL_BUFFER, GFA_BUFFER, ROBOT_BUFFER
from fps_coords.design import default_collision_model
from fps_coords.nodes.logic import ROBOT_DEFAULTS, robot_logic

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: robot node parameter -> CollisionModel keyword
NODE_TO_MODEL = dict(collision_buffer="buffer", fiducial_buffer="fiducial_buffer", gfa_buffer="gfa_buffer",
                     gfa_edge_distance="gfa_edge_distance", gfa_half_length="gfa_half_length",
                     park_alpha="fallback_alpha", park_beta="fallback_beta")


def same_model(a, b):
    assert np.array_equal(a.buffers, b.buffers)
    assert np.array_equal(a.fiducial_buffers, b.fiducial_buffers)
    assert np.array_equal(a.gfa_buffers, b.gfa_buffers)
    assert np.array_equal(a.gfa_segments, b.gfa_segments)
    assert np.array_equal(a.robot_pairs, b.robot_pairs) and np.array_equal(a.gfa_pairs, b.gfa_pairs)


def test_library_defaults_are_the_model_keyword_defaults():
    import inspect

    sig = inspect.signature(CollisionModel.__init__).parameters
    assert {k: sig[k].default for k in COLLISION_DEFAULTS} == COLLISION_DEFAULTS
    assert (COLLISION_DEFAULTS["buffer"], COLLISION_DEFAULTS["fiducial_buffer"],
            COLLISION_DEFAULTS["gfa_buffer"]) == (ROBOT_BUFFER, FIDUCIAL_BUFFER, GFA_BUFFER)


def test_robot_node_defaults_are_the_library_defaults():
    assert {m: ROBOT_DEFAULTS[n] for n, m in NODE_TO_MODEL.items()} == COLLISION_DEFAULTS


@pytest.mark.parametrize("site", ["APO", "LCO"])
def test_node_design_and_library_build_the_same_model(site):
    inst = Instrument(site)
    lib = CollisionModel(inst.metrology)
    same_model(default_collision_model(inst), lib)
    same_model(robot_logic(inst)[0].collisions, lib)
    # the design generator's margin grows every buffer of the same model, nothing else
    m = default_collision_model(inst, margin=0.1)
    assert np.allclose(m.buffers, lib.buffers + 0.1) and np.allclose(m.gfa_buffers, lib.gfa_buffers + 0.1)
    assert np.allclose(m.fiducial_buffers, lib.fiducial_buffers + 0.1)
    assert np.array_equal(m.gfa_segments, lib.gfa_segments)


def test_robot_yaml_does_not_restate_other_collision_values():
    with open(os.path.join(ROOT, "config", "nodes", "robot.yaml"), encoding="utf-8") as fh:
        params = yaml.safe_load(fh)["/**"]["ros__parameters"]
    for name in NODE_TO_MODEL:
        if name in params:
            assert params[name] == ROBOT_DEFAULTS[name], f"robot.yaml {name}={params[name]} != library default"


def test_robot_node_declares_the_library_defaults():
    rclpy = pytest.importorskip("rclpy")
    from fps_coords.nodes.robot import RobotNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = RobotNode(context=ctx)
        try:
            declared = {n: node.get_parameter(n).value for n in ROBOT_DEFAULTS}
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    assert declared == ROBOT_DEFAULTS
