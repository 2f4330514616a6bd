# Field node. scale_min/scale_max: plausible range of the guider's applied scale.
# scale_wait_s: wall seconds a boresight may wait for the guider's answer to the previous one.
/**:
  ros__parameters:
    site: APO
    scale_min: 0.99
    scale_max: 1.01
    scale_wait_s: 1.0
