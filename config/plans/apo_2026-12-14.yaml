# A full APO night in December (10 h 10 min): ten fields, each observed around its transit.
name: apo-2026-12-14
site: APO
night: {start: "2026-12-14T01:30:00", end: "2026-12-14T11:40:00"}   # UTC, end of evening to start of morning astronomical twilight
boresight_rate_hz: 1.0           # pointing updates = guider iterations per sim second
overhead_s: 300                  # field change (slew, acquisition, configuration) between 'next' fields
weather:
  temperature: {start: 7.0, end: 0.0, tau_h: 3.0}   # C: exponential cooling after dusk
  humidity: 0.25
truth:
  seed: 7
  initial_error_ppm: 300         # the guider starts from the site's default scale
  ppm_per_c: 15.0                # thermal plate-scale coefficient (assumed)
  drift_ppm_per_hour: 0.0
  rotation_deg: 0.002
  offset_mm: [0.01, -0.005]
  centroid_noise_pix: 0.05
fields:   # 4 x 825 s + 300 s overhead = 1 h each; RA = local sidereal time at the window's middle
  - {name: f01, field_id: 2001, ra: 6.3, dec: 20.0, position_angle: 0.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 1}
  - {name: f02, field_id: 2002, ra: 22.6, dec: 35.0, position_angle: 17.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 2}
  - {name: f03, field_id: 2003, ra: 37.7, dec: 15.0, position_angle: 34.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 3}
  - {name: f04, field_id: 2004, ra: 52.7, dec: 50.0, position_angle: 51.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 4}
  - {name: f05, field_id: 2005, ra: 67.7, dec: 25.0, position_angle: 8.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 5}
  - {name: f06, field_id: 2006, ra: 82.8, dec: 40.0, position_angle: 25.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 6}
  - {name: f07, field_id: 2007, ra: 97.8, dec: 10.0, position_angle: 42.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 7}
  - {name: f08, field_id: 2008, ra: 112.9, dec: 30.0, position_angle: 59.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 8}
  - {name: f09, field_id: 2009, ra: 127.9, dec: 55.0, position_angle: 16.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 9}
  - {name: f10, field_id: 2010, ra: 142.9, dec: 20.0, position_angle: 33.0, start: next,
     exposure_s: 825, n_exposures: 4, design: generate, design_seed: 10}
