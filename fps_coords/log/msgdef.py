"""ROS 2 message definitions for MCAP schemas (no rclpy import).

:func:`full_msg_definition` assembles the text rosbag2 writes into a ``ros2msg`` schema: the
root ``.msg`` file followed by every dependency, depth first in sorted order, each after a line
of 80 ``=`` and a ``MSG: pkg/Type`` header (the same algorithm as rosbag2_cpp's
LocalMessageDefinitionSource; Foxglove rejects ``MSG: pkg/msg/Type`` headers). The ``.msg``
files come from ``<sys.prefix>/share/<pkg>/msg`` where the pip ROS wheels install them.
"""

import functools
import importlib
import os
import re
import struct
import sys

from .errors import LogError

_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string", "wstring"}
#: Root field types whose first 8 CDR bytes after the encapsulation header are a stamp
#: (int32 sec, uint32 nanosec): ``std_msgs/Header header`` and ``builtin_interfaces/Time``.
_STAMP_FIRST = {"std_msgs/Header", "Header", "builtin_interfaces/Time", "time"}


def ros_type_name(cls):
    """``sensor_msgs.msg.JointState`` -> ``'sensor_msgs/msg/JointState'``."""
    pkg, iface = cls.__module__.split(".")[:2]
    return f"{pkg}/{iface}/{cls.__name__}"


def split_type_name(type_name):
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'Type')``."""
    parts = type_name.split("/")
    if len(parts) not in (2, 3) or not all(parts):
        raise LogError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return parts[0], parts[-1]


def _share_dirs():
    seen = []
    for prefix in (sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        if prefix and prefix not in seen:
            seen.append(prefix)
    return seen


@functools.lru_cache(maxsize=None)
def msg_file_text(pkg, name):
    """The text of ``share/<pkg>/msg/<name>.msg``."""
    for prefix in _share_dirs():
        path = os.path.join(prefix, "share", pkg, "msg", name + ".msg")
        if os.path.exists(path):
            with open(path, encoding="utf-8") as fh:
                return fh.read()
    raise LogError(f"no definition file for {pkg}/msg/{name} under {_share_dirs()}")


@functools.lru_cache(maxsize=None)
def full_msg_definition(type_name):
    """The rosbag2-style full definition text of ``type_name`` (dependencies included)."""
    seen = set()

    def rec(pkg, name):
        text = msg_file_text(pkg, name)
        deps = sorted({t if "/" in t else f"{pkg}/{t}" for t in _FIELD_TYPE.findall(text) if t not in _PRIMITIVES})
        for dep in deps:
            if dep in seen:
                continue
            seen.add(dep)
            dpkg, dname = dep.split("/")[0], dep.split("/")[-1]
            text += "\n" + "=" * 80 + "\n" + f"MSG: {dep}\n" + rec(dpkg, dname)
        return text

    return rec(*split_type_name(type_name))


def first_field_type(definition):
    """Type of the first field of the root message of a definition text (None if it has none)."""
    for line in definition.split("\n"):
        if line.startswith("=" * 10):
            return None
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        words = line.split()
        if len(words) >= 2 and "=" not in line:  # "int32 X=1" / "int32 X = 1" are constants
            return words[0].split("[")[0]
    return None


def has_leading_stamp(definition):
    """True when the message starts with a Header or a Time (its CDR bytes 4..12 are a stamp)."""
    first = first_field_type(definition)
    return first in _STAMP_FIRST


def cdr_leading_stamp_ns(data):
    """The stamp in the first 8 bytes after the 4-byte CDR encapsulation header, in ns, or None."""
    if len(data) < 12:
        return None
    endian = "<" if data[1] & 1 else ">"
    sec, nanosec = struct.unpack_from(endian + "iI", data, 4)
    return sec * 1_000_000_000 + nanosec


@functools.lru_cache(maxsize=None)
def message_class(type_name):
    """The Python message class of ``'pkg/msg/Type'`` (imports ``pkg.msg`` on first use)."""
    pkg, name = split_type_name(type_name)
    iface = type_name.split("/")[1] if type_name.count("/") == 2 else "msg"
    try:
        module = importlib.import_module(f"{pkg}.{iface}")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise LogError(f"cannot import message type {type_name!r}: {exc}") from None
