"""ROS 2 nodes of fps_coords: thin rclpy adapters (one module per node) around the plain logic
classes of :mod:`fps_coords.nodes.logic` (which never imports rclpy).

Nodes: ``design``, ``pointing``, ``field``, ``robot``, ``guider``, ``camera``, ``markers``; each module has
``main(args=None)``. :mod:`fps_coords.nodes.compose` runs any set of them in one process.
Importing this package does not import rclpy.
"""

NODE_NAMES = ("design", "pointing", "field", "robot", "guider", "camera", "markers")
