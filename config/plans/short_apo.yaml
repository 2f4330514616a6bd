# A short APO night for tests and laptops: 2 fields x 2 exposures of 60 s at 1 Hz (~4.5 min sim).
# The truth drifts fast (60 ppm/h plus a 2 C/h fall at -15 ppm/C: +90 ppm/h) so tracking shows in minutes.
name: short-apo
site: APO
night: {start: "2026-12-14T04:00:00", end: "2026-12-14T05:00:00"}
boresight_rate_hz: 1.0
overhead_s: 120                 # field change: fold (~30 s) + slew + unfold (~30 s)
weather:
  temperature: {start: 6.0, end: 4.0}     # linear from dusk to the plan's end
  humidity: 0.3
truth:
  seed: 11
  initial_error_ppm: 300
  ppm_per_c: -15.0               # the scale grows as it cools
  drift_ppm_per_hour: 60.0
  rotation_deg: 0.002
  offset_mm: [0.01, -0.005]
  centroid_noise_pix: 0.05
fields:
  - {name: s1, field_id: 9001, ra: 37.0, dec: 25.0, position_angle: 0.0, start: next,
     exposure_s: 60, n_exposures: 2, design: generate, design_seed: 1}
  - {name: s2, field_id: 9002, ra: 45.0, dec: 40.0, position_angle: 30.0, start: next,
     exposure_s: 60, n_exposures: 2, design: generate, design_seed: 2}
