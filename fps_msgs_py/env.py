"""Process environment for ROS 2 processes of fps_coords (no ROS import here).

Call :func:`configure_ros_environment` before ``rclpy.init()`` in every node
``main`` and launcher, and in test set-up. It only fills in variables the user
has not set, so an operator can still choose a wider discovery range or their
own Fast DDS profile. The first call in a process prints one line to stderr
saying which discovery range, domain and profile are in force and where each
came from (:func:`describe_ros_environment`), so a process that talks to the
LAN never does so silently.

``--network`` (:data:`NETWORK_FLAG`, accepted by the node executables,
``fps-launch``, ``fps-compose``, ``fps-night`` and ``fps-replay``) makes the
default range ``SUBNET`` instead of ``LOCALHOST``; a range set in the
environment still wins.
"""

import os
import sys

#: Absolute path of the Fast DDS profile shipped with this package.
FASTDDS_PROFILE_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fastdds_localhost.xml")

#: Defaults applied by :func:`configure_ros_environment`.
#:
#: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: the default range (SUBNET)
#: multicasts discovery to the LAN; our machines must keep discovery on the host.
#: ``FASTRTPS_DEFAULT_PROFILES_FILE``: faster participant announcements, so a late
#: subscriber sees a latched topic in ~0.1 s instead of up to ~2.6 s.
ROS_ENVIRONMENT_DEFAULTS = {
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    "FASTRTPS_DEFAULT_PROFILES_FILE": FASTDDS_PROFILE_PATH,
}


#: Command-line flag that asks for discovery beyond this host (see :func:`wants_network`).
NETWORK_FLAG = "--network"

#: Discovery range used for ``--network`` when the user has not set one.
NETWORK_RANGE = "SUBNET"

_RANGE = "ROS_AUTOMATIC_DISCOVERY_RANGE"
_PROFILE = "FASTRTPS_DEFAULT_PROFILES_FILE"
_announced = False


def wants_network(argv):
    """True if ``argv`` (a full ``sys.argv``-like list) has ``--network`` among the user's
    arguments, i.e. not inside a ``--ros-args ... [--]`` section."""
    in_ros = False
    for a in list(argv or [])[1:]:
        if a == "--ros-args":
            in_ros = True
        elif in_ros and a == "--":
            in_ros = False
        elif not in_ros and a == NETWORK_FLAG:
            return True
    return False


def configure_ros_environment(environ=None, *, network=False, announce=True):
    """Fill in the ROS 2 environment defaults of this project, keeping user settings.

    Parameters
    ----------
    environ : MutableMapping[str, str], optional
        The environment to update; ``os.environ`` by default. Pass a copy of
        ``os.environ`` to prepare the ``env=`` of a child process.
    network : bool, optional
        The user passed ``--network``: default the discovery range to
        ``SUBNET`` (other hosts of the LAN) instead of ``LOCALHOST``.
    announce : bool, optional
        Print :func:`describe_ros_environment` to stderr, once per process
        (the first call that announces wins; later calls stay quiet).

    Returns
    -------
    MutableMapping[str, str]
        ``environ`` (updated in place), for chaining.

    Notes
    -----
    Must run before ``rclpy.init()``: rcl reads these variables when the
    context is initialised, Fast DDS when the first participant is created.
    Variables already present (even if empty) are left untouched.
    """
    global _announced
    if environ is None:
        environ = os.environ
    user = {name for name in (_RANGE, _PROFILE, "ROS_DOMAIN_ID") if name in environ}
    if network:
        environ.setdefault(_RANGE, NETWORK_RANGE)
    for name, value in ROS_ENVIRONMENT_DEFAULTS.items():
        environ.setdefault(name, value)
    if announce and not _announced:
        _announced = True
        origin = {n: "from the environment" if n in user else "fps default" for n in (_RANGE, _PROFILE)}
        origin["ROS_DOMAIN_ID"] = "from the environment" if "ROS_DOMAIN_ID" in user else "ROS default"
        if network and _RANGE not in user:
            origin[_RANGE] = "--network"
        try:
            print(f"{_program()}: {describe_ros_environment(environ, origin)}", file=sys.stderr, flush=True)
        except (OSError, ValueError):  # no usable stderr (closed, a broken pipe): say nothing rather than fail
            pass
    return environ


def describe_ros_environment(environ=None, origin=None):
    """One line: the discovery range, the domain, the Fast DDS profile and the RMW in force,
    each with where it came from (``origin`` {variable: text}; without it, "set" or "default")."""
    environ = os.environ if environ is None else environ
    origin = origin or {}

    def why(name, default_text="default"):
        return origin.get(name) or ("set" if name in environ else default_text)

    rng = environ.get(_RANGE) or "SUBNET (ROS default)"
    hint = "; ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET or --network to reach other hosts" \
        if environ.get(_RANGE) == "LOCALHOST" else ""
    domain = environ.get("ROS_DOMAIN_ID") or "0"
    profile = environ.get(_PROFILE) or "none"
    rmw = environ.get("RMW_IMPLEMENTATION") or "rmw_fastrtps_cpp (default)"
    return (f"ROS discovery {rng} ({why(_RANGE)}{hint}), ROS_DOMAIN_ID {domain} ({why('ROS_DOMAIN_ID', 'ROS default')}), "
            f"Fast DDS profile {profile} ({why(_PROFILE)}), RMW {rmw}")


def _program():
    """A short name of this process: fps-robot-node, launch_suite.py, fps_coords.nodes.robot, ..."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if spec is not None and spec.name and spec.name != "__main__":  # python -m fps_coords.nodes.robot
        return spec.name.removesuffix(".__main__")
    argv0 = sys.argv[0] if sys.argv and sys.argv[0] else "python"
    return os.path.basename(argv0)
