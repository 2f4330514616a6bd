# Freshness (contract v2): max_input_age_s = oldest input acted on, s of the node clock (0 = off);
# watchdog_s = warn when an expected input has not come for this many wall seconds (0 = off).
# Simulated guide cameras: the "true" sky. true_scale 0.0 = the site's scale; rotation deg;
# offsets mm in the wok; noise_pix: Gaussian centroid noise; seed: noise seed.
/**:
  ros__parameters:
    site: APO
    true_scale: 0.0
    rotation: 0.0
    offset_x: 0.0
    offset_y: 0.0
    noise_pix: 0.05
    seed: 0
    max_input_age_s: 5.0
    watchdog_s: 10.0
