# Robot node. park_alpha/park_beta: fold position (deg) of robots without a reachable target.
/**:
  ros__parameters:
    site: APO
    park_alpha: 0.0
    park_beta: 180.0
