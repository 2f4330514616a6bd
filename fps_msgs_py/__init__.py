"""fps_msgs_py: the message contract of the fps_coords ROS 2 node suite.

- :mod:`fps_msgs_py.env`: ROS environment defaults (no ROS import)
- :class:`MessageError`: the package's one exception type

Importing this package does not import ROS, so ``fps_msgs_py.env`` is usable
from test set-up and launchers before (or without) rclpy.
"""

from .env import FASTDDS_PROFILE_PATH, configure_ros_environment
from .errors import MessageError

__all__ = ["FASTDDS_PROFILE_PATH", "MessageError", "configure_ros_environment"]
