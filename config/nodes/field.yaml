# Field node. scale_min/scale_max: plausible range of the guider's applied scale.
/**:
  ros__parameters:
    site: APO
    scale_min: 0.99
    scale_max: 1.01
