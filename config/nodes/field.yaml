# Freshness (contract v2): max_input_age_s = oldest input acted on, s of the node clock (0 = off);
# watchdog_s = warn when an expected input has not come for this many wall seconds (0 = off).
# Field node. scale_min/scale_max: plausible range of the guider's applied scale.
# scale_wait_s: wall seconds a boresight may wait for the guider's answer to the previous one: 0 in real
# time (the newest scale at hand, named in the lineage columns); fps-night's lockstep sets 5 (reruns identical).
/**:
  ros__parameters:
    site: APO
    scale_min: 0.99
    scale_max: 1.01
    scale_wait_s: 0.0
    max_input_age_s: 5.0
    watchdog_s: 10.0
