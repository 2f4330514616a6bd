# Freshness (contract v2): max_input_age_s = oldest input acted on, s of the node clock (0 = off);
# watchdog_s = warn when an expected input has not come for this many wall seconds (0 = off).
# Guider node (fps_coords.nodes.logic.GuiderModel). default_scale 0.0 = the site's scale.
/**:
  ros__parameters:
    site: APO
    default_scale: 0.0
    min_stars: 4
    max_rms_mm: 0.05
    max_jump_ppm: 2000.0
    min_points: 3
    max_age_s: 600.0
    recency_s: 120.0
    clip_sigma: 3.0
    max_step_ppm: 100.0
    max_input_age_s: 5.0
    watchdog_s: 10.0
