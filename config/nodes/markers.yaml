# Markers node: /fps/markers (visualization_msgs/MarkerArray, frame wok, metres) from the robot status.
/**:
  ros__parameters:
    site: APO
