"""Process environment for ROS 2 processes of fps_coords (no ROS import here).

Call :func:`configure_ros_environment` before ``rclpy.init()`` in every node
``main`` and launcher, and in test set-up. It only fills in variables the user
has not set, so an operator can still choose a wider discovery range or their
own Fast DDS profile.
"""

import os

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


def configure_ros_environment(environ=None):
    """Fill in the ROS 2 environment defaults of this project, keeping user settings.

    Parameters
    ----------
    environ : MutableMapping[str, str], optional
        The environment to update; ``os.environ`` by default. Pass a copy of
        ``os.environ`` to prepare the ``env=`` of a child process.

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
    if environ is None:
        environ = os.environ
    for name, value in ROS_ENVIRONMENT_DEFAULTS.items():
        environ.setdefault(name, value)
    return environ
