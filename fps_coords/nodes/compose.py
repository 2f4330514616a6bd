"""Composition: several fps_coords nodes in one process on one SingleThreadedExecutor.

``python -m fps_coords.nodes.compose [--params-dir DIR] design pointing field robot ...``
(default: all nodes). Parameters come from ``<params-dir>/<node>.yaml`` (the ``/**`` section),
then ``--params-json '{"<node>": {"<name>": value}}'``; ``--ros-args -p`` rules apply to every node.
"""

import argparse
import importlib
import json
import os
import signal
import sys
import threading

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from fps_msgs_py import configure_ros_environment
from fps_msgs_py.env import wants_network

from . import NODE_NAMES
from ._ros import enable_stack_dumps, node_teardown

NODE_CLASSES = dict(design="DesignNode", pointing="PointingNode", field="FieldNode", robot="RobotNode",
                    guider="GuiderNode", camera="CameraNode", markers="MarkersNode",
                    positioners="PositionersNode", fvc_camera="FVCCameraNode", fvc="FVCNode")


def default_params_dir():
    from ..config import config_dir

    return os.path.join(str(config_dir()), "nodes")


def yaml_parameters(path):
    """The ``/**`` (or any node's) ros__parameters of a node parameter file, as a dict."""
    import yaml

    if not path or not os.path.exists(path):
        return {}
    with open(path, encoding="utf-8") as fh:
        doc = yaml.safe_load(fh) or {}
    out = {}
    for section in doc.values():
        out.update((section or {}).get("ros__parameters", {}))
    return out


def build_nodes(names, params=None, params_dir=None, context=None):
    """Nodes ``names`` with parameters from ``params_dir`` YAML files plus ``params[name]`` overrides."""
    params = params or {}
    params_dir = default_params_dir() if params_dir is None else params_dir
    nodes = []
    for name in names:
        values = yaml_parameters(os.path.join(params_dir, f"{name}.yaml"))
        values.update(params.get(name, {}))
        cls = getattr(importlib.import_module(f"fps_coords.nodes.{name}"), NODE_CLASSES[name])
        nodes.append(cls(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))
    return nodes


def main(args=None):
    """Run the chosen nodes on one executor until SIGINT / SIGTERM.

    rclpy's own signal handlers are off here: with many nodes on one executor a signal landing
    inside ``take_message`` raised a RuntimeError at shutdown (exit 1, seen once in a night run).
    The handlers below only set an event; the loop exits between callbacks (at most 0.1 s late)
    and everything is torn down in order — the verified pattern B of the project's ROS notes.
    """
    args = sys.argv if args is None else args
    configure_ros_environment(network=wants_network(args))
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    enable_stack_dumps()
    user = rclpy.utilities.remove_ros_args(args)[1:]
    p = argparse.ArgumentParser(prog="fps-compose", description=__doc__.splitlines()[0])
    p.add_argument("nodes", nargs="*", help=f"nodes to run (default all): {' '.join(NODE_NAMES)}")
    p.add_argument("--params-dir", default=None)
    p.add_argument("--params-json", default="{}", help='per-node overrides, {"pointing": {"rate_hz": 2.0}}')
    p.add_argument("--network", action="store_true", help="discovery on the LAN (SUBNET) unless "
                   "ROS_AUTOMATIC_DISCOVERY_RANGE is set; default LOCALHOST")
    opts = p.parse_args(user)
    unknown = [n for n in opts.nodes if n not in NODE_NAMES]
    if unknown:
        p.error(f"unknown nodes {unknown}; choose from {list(NODE_NAMES)}")
    nodes = []
    executor = SingleThreadedExecutor()
    try:
        nodes = build_nodes(opts.nodes or NODE_NAMES, json.loads(opts.params_json), params_dir=opts.params_dir)
        for n in nodes:
            executor.add_node(n)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        with node_teardown():  # a slow teardown says where; the middleware part is bounded
            executor.shutdown()
            for n in nodes:
                n.destroy_node()
            rclpy.try_shutdown()


if __name__ == "__main__":
    main()
