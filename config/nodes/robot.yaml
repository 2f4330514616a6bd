# Freshness (contract v2): max_input_age_s = oldest input acted on, s of the node clock (0 = off);
# watchdog_s = warn when an expected input has not come for this many wall seconds (0 = off).
# Robot node. park_alpha/park_beta: fold position (deg) of robots without a reachable target.
/**:
  ros__parameters:
    site: APO
    park_alpha: 0.0
    park_beta: 180.0
    max_input_age_s: 5.0
    watchdog_s: 10.0
    # Moves (issue 13): plan and publish the collision-free move to each new design's first
    # configuration on /fps/robot/trajectory; the folded lattice (deg); robots that never move.
    trajectories: true
    fold_alpha: 10.0
    fold_beta: 170.0
    broken_ids: [0]
