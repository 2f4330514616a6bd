"""fps_msgs_py: the message contract of the fps_coords ROS 2 node suite.

Topic names, message types, QoS profiles, frame ids, units and record schemas
(:mod:`fps_msgs_py.topics`), and typed converters between numpy arrays
(degrees, mm, pixels) and standard ROS 2 messages:

- :mod:`fps_msgs_py.pointcloud`: structured arrays <-> ``sensor_msgs/PointCloud2``
- :mod:`fps_msgs_py.schema`: per-topic columns, units, checks
- :mod:`fps_msgs_py.joints`: arm angles <-> ``sensor_msgs/JointState``
- :mod:`fps_msgs_py.stamps`: header stamps <-> ns <-> Julian Date (UTC)
- :mod:`fps_msgs_py.diagnostics`: ``diagnostic_msgs`` for per-row problems
- :mod:`fps_msgs_py.flags`: flag bits and codes (no ROS import)
- :mod:`fps_msgs_py.env`: ROS environment defaults (no ROS import)

Importing this package does not import ROS: :class:`MessageError`,
:func:`configure_ros_environment` and the flag enums are plain Python, and
the ROS-side names below load their module (and the message packages) on
first use. That keeps ``fps_msgs_py.env`` usable from test set-up and launchers
before (or without) rclpy.
"""

import importlib

from .env import FASTDDS_PROFILE_PATH, configure_ros_environment
from .errors import MessageError
from .flags import BoresightFlags, FiberType, RobotFlags, Site, WokTargetFlags

_LAZY = {
    "records_to_point_cloud": "pointcloud",
    "point_cloud_to_records": "pointcloud",
    "point_fields": "pointcloud",
    "Column": "schema",
    "RecordSchema": "schema",
    "angles_to_joint_state": "joints",
    "joint_state_to_angles": "joints",
    "joint_names": "joints",
    "stamp_to_ns": "stamps",
    "ns_to_stamp": "stamps",
    "to_stamp": "stamps",
    "make_header": "stamps",
    "ns_to_jd": "stamps",
    "jd_to_ns": "stamps",
    "stamp_to_jd": "stamps",
    "jd_to_stamp": "stamps",
    "Level": "diagnostics",
    "diagnostic_status": "diagnostics",
    "diagnostic_array": "diagnostics",
    "flags_status": "diagnostics",
    "status_level": "diagnostics",
    "Topic": "topics",
    "RecordTopic": "topics",
    "TOPICS": "topics",
    "RECORD_TOPICS": "topics",
    "LATCHED": "topics",
    "LATCHED_HISTORY": "topics",
    "STREAM": "topics",
    "STREAM_OFFERED": "topics",
    "CLOCK": "topics",
}

__all__ = [
    "FASTDDS_PROFILE_PATH",
    "BoresightFlags",
    "FiberType",
    "MessageError",
    "RobotFlags",
    "Site",
    "WokTargetFlags",
    "configure_ros_environment",
    *_LAZY,
]


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
