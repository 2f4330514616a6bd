"""MCAP logs of the node suite: record, read, replay, inspect, export, compare.

The files are ROS 2 MCAP in the rosbag2 layout (profile ``ros2``, schemas ``pkg/msg/Type`` in
``ros2msg`` with the full definition text, channels ``cdr``), readable by any ROS 2 / Foxglove tool.

- :mod:`.msgdef`   definition text assembly, type names, message classes (lazy imports)
- :mod:`.writer`   :class:`LogWriter` (chunked, zstd, CRCs, metadata records)
- :mod:`.reader`   :class:`LogReader` (summary-indexed; scans and recovers damaged files)
- :mod:`.recorder` :class:`RecordSession`: counts, drop detection, metadata (node: fps_coords.nodes.recorder)
- :mod:`.player`   :class:`PlaybackPlan`: selection, remapping, timing, loop (node: fps_coords.nodes.player)
- :mod:`.inspect`  summaries and CSV export; :mod:`.compare` regression replay; :mod:`.cli` ``fps-log``

Importing this package or the writer/reader imports no rclpy (deserialisation imports it on use).
"""

from .errors import LogError

__all__ = ["LogError"]
