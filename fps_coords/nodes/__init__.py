"""ROS 2 nodes of fps_coords: thin rclpy adapters (one module per node) around the plain logic
classes of :mod:`fps_coords.nodes.logic` (which never imports rclpy).

Nodes: ``design``, ``pointing``, ``field``, ``robot``, ``guider``, ``camera``, ``markers``, ``positioners`` (the simulated FPS),
``fvc_camera`` (the simulated Fibre Viewing Camera), ``fvc`` (its fit and the correction); each module has
``main(args=None)``. :mod:`fps_coords.nodes.compose` runs any set of them in one process.
Importing this package does not import rclpy.
"""

NODE_NAMES = ("design", "pointing", "field", "robot", "guider", "camera", "markers", "positioners", "fvc_camera", "fvc")

#: ROS namespace of every fps_coords node (and of fps-replay's player): the nodes are ``/fps/robot``,
#: ``/fps/camera``, ... so they never clash with another package's ``/robot`` or ``/camera``, and
#: their names line up with their topics (``/fps/robot/status``). Topics, /diagnostics and /clock
#: are absolute names, so the namespace moves nothing else. A second suite on the same domain can
#: take another one with ``--ros-args -r __ns:=/fps2``. Diagnostic status names and log lines keep
#: the short name (``robot: collision``; the logger is ``fps.robot``).
NAMESPACE = "fps"
