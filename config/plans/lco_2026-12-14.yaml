# A full LCO night in December (8 h, the southern summer): eight fields, each observed around its transit.
name: lco-2026-12-14
site: LCO
night: {start: "2026-12-14T01:00:00", end: "2026-12-14T09:00:00"}   # UTC, end of evening to start of morning astronomical twilight
boresight_rate_hz: 1.0           # pointing updates = guider iterations per sim second
overhead_s: 300                  # field change (slew, acquisition, configuration) between 'next' fields
weather:
  temperature: {start: 14.0, end: 9.0, tau_h: 3.0}   # C: exponential cooling after dusk
  humidity: 0.25
truth:
  seed: 8
  initial_error_ppm: 300         # the guider starts from the site's default scale
  ppm_per_c: 15.0                # thermal plate-scale coefficient (assumed)
  drift_ppm_per_hour: 0.0
  rotation_deg: 0.002
  offset_mm: [0.01, -0.005]
  centroid_noise_pix: 0.05
fields:   # 4 x 825 s + 300 s overhead = 1 h each; RA = local sidereal time at the window's middle
  - {name: f01, field_id: 3001, ra: 33.9, dec: -30.0, position_angle: 0.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 1}
  - {name: f02, field_id: 3002, ra: 50.2, dec: -45.0, position_angle: 17.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 2}
  - {name: f03, field_id: 3003, ra: 65.3, dec: -20.0, position_angle: 34.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 3}
  - {name: f04, field_id: 3004, ra: 80.3, dec: -60.0, position_angle: 51.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 4}
  - {name: f05, field_id: 3005, ra: 95.3, dec: -10.0, position_angle: 8.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 5}
  - {name: f06, field_id: 3006, ra: 110.4, dec: -35.0, position_angle: 25.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 6}
  - {name: f07, field_id: 3007, ra: 125.4, dec: -50.0, position_angle: 42.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 7}
  - {name: f08, field_id: 3008, ra: 140.5, dec: -25.0, position_angle: 59.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 8}
