# Pointing node. ra/dec/position_angle/field_id: the field until a design field arrives (deg).
# rate_hz: boresight publication rate on the ROS clock. altitude_limit: deg (APO site value).
/**:
  ros__parameters:
    site: APO
    field_id: 0
    ra: 35.0
    dec: 20.0
    position_angle: 12.0
    rate_hz: 1.0
    altitude_limit: 30.0
