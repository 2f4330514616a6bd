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
    # configuration on /fps/robot/trajectory (off by default: the planning, 0.4-3 s, runs in the
    # wok-target callback and would hold up a free-running suite's commands; fps-night turns it on
    # with the positioners, in lockstep); the folded lattice (deg); robots that never move.
    trajectories: false
    fold_alpha: 10.0
    fold_beta: 170.0
    broken_ids: [0]
