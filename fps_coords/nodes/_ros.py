"""Shared rclpy plumbing of the fps_coords nodes: parameters with validation, problems
reported once (log) and as /diagnostics, and the Jazzy-safe ``main``."""

import math
import sys

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from fps_msgs_py import MessageError, configure_ros_environment
from fps_msgs_py.diagnostics import Level, diagnostic_array, diagnostic_status
from fps_msgs_py.stamps import stamp_to_ns
from fps_msgs_py.topics import DIAGNOSTICS


def finite(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def positive(v):
    return finite(v) and v > 0


def non_negative(v):
    return finite(v) and v >= 0


def site_ok(v):
    """True for a site name config/sites.yaml knows ("APO", "LCO")."""
    from ..errors import FPSError
    from ..sites import get_site

    try:
        get_site(v)
        return True
    except FPSError:
        return False


class FPSNode(Node):
    """A node with validated parameters and once-per-problem reporting.

    ``declare(name, default, check, description)``: ``check(value) -> bool`` is run by the
    on-set callback, which vetoes a bad value with a reason naming the parameter and the value.
    ``problem(key, message)`` logs the first occurrence of ``key`` (until ``resolve(key)``) and
    publishes a /diagnostics status every time.
    """

    def __init__(self, name, **kwargs):
        super().__init__(name, **kwargs)
        self._checks = {}
        self._descriptions = {}
        self._reported = set()
        self.diagnostics_pub = self.create_publisher(DIAGNOSTICS.msg_type, DIAGNOSTICS.name, DIAGNOSTICS.qos)
        self.add_on_set_parameters_callback(self._on_set)

    def declare(self, name, default, check=None, description="", read_only=False):
        """``read_only``: fixed at start-up (``site``, ``metrology``: what the node loaded); a change at
        run time is refused by rclpy with a reason."""
        self._checks[name] = check
        self._descriptions[name] = description
        value = self.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                          read_only=read_only)).value
        if check is not None and not check(value):
            raise ValueError(f"{self.get_name()}: parameter {name}={value!r} is invalid ({description})")
        return value

    def declare_instrument(self):
        """Declare the read-only ``site`` and ``metrology`` parameters and load that Instrument.

        ``metrology`` '' means the site's shipped folder; metrology of another site is refused
        (CalibrationError at start-up)."""
        from ..instrument import Instrument

        site = self.declare("site", "APO", site_ok, "site name", read_only=True)
        metrology = self.declare("metrology", "", lambda v: isinstance(v, str),
                                 "metrology folder ('' = the site's shipped one)", read_only=True)
        return Instrument(site, metrology=metrology or None)

    def param(self, name):
        return self.get_parameter(name).value

    def _on_set(self, params):
        for p in params:
            check = self._checks.get(p.name)
            if check is not None and not check(p.value):
                return SetParametersResult(successful=False,
                                           reason=f"{p.name}={p.value!r} is invalid ({self._descriptions.get(p.name)})")
        return SetParametersResult(successful=True)

    def now_ns(self):
        return self.get_clock().now().nanoseconds

    def problem(self, key, message, level=Level.WARN, values=None, stamp_ns=None):
        if key not in self._reported:
            self._reported.add(key)
            (self.get_logger().error if level == Level.ERROR else self.get_logger().warning)(message)
        self.publish_status(diagnostic_status(level, f"{self.get_name()}: {key}", message, values), stamp_ns)

    def resolve(self, key):
        self._reported.discard(key)

    def decode(self, topic, msg, key, what, check=None):
        """``topic.from_msg(msg)`` (then ``check(rows)``, which may raise) or None when the message
        is malformed: reported as problem ``key`` ("ignored <what>: <reason>") and the node keeps
        its last good state. A good message clears the problem so the next bad one is logged again."""
        from ..errors import FPSError

        try:
            rows = topic.from_msg(msg)
            if check is not None:
                check(rows)
        except (MessageError, FPSError) as exc:
            self.problem(key, f"ignored {what}: {exc}")
            return None
        self.resolve(key)
        return rows

    def on_field_id(self, msg):
        """DESIGN_FIELD callback of nodes that only need the current field id."""
        from fps_msgs_py.topics import DESIGN_FIELD

        rows = self.decode(DESIGN_FIELD, msg, "bad_field", "design field")
        if rows is not None:
            self.field_id = int(rows[0]["field_id"])

    def on_guide_stars(self, msg):
        """DESIGN_GUIDE_STARS callback: keeps the design's guide stars as columns in ``self.stars``."""
        from fps_msgs_py.topics import DESIGN_GUIDE_STARS

        rows = self.decode(DESIGN_GUIDE_STARS, msg, "bad_guide_stars", "guide stars")
        if rows is not None:
            self.stars = {n: rows[n] for n in rows.dtype.names}

    def publish_status(self, status, stamp_ns=None):
        stamp = self.now_ns() if stamp_ns is None else stamp_ns
        self.diagnostics_pub.publish(diagnostic_array([status], max(int(stamp), 0)))


def header_ns(msg):
    return stamp_to_ns(msg.header.stamp)


def run(node_class, args=None):
    """The Jazzy-safe main: init, spin, quiet on Ctrl-C / SIGTERM / shutdown races, always clean up."""
    configure_ros_environment()
    rclpy.init(args=sys.argv if args is None else args)
    node = None
    try:
        node = node_class()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001 - the same shutdown race, met while tearing down
                if rclpy.ok():
                    raise
        rclpy.try_shutdown()
