# Fields that change every minute (contract v2 stress test): 8 fields x 1 exposure of 60 s at 1 Hz,
# 10 s between fields, at LCO. Every field change must be atomic for every node (fps-log audit).
name: fast-changes-lco
site: LCO
night: {start: "2026-12-14T04:00:00", end: "2026-12-14T05:00:00"}
boresight_rate_hz: 1.0
overhead_s: 10
weather:
  temperature: {start: 6.0, end: 4.0}
  humidity: 0.3
truth:
  seed: 5
  initial_error_ppm: 300
  ppm_per_c: -15.0
  drift_ppm_per_hour: 60.0
  rotation_deg: 0.002
  offset_mm: [0.01, -0.005]
  centroid_noise_pix: 0.05
fields:
  - {name: c1, field_id: 9201, ra: 58.0, dec: -30.0, position_angle: 13.0, start: next,
     exposure_s: 60, n_exposures: 1, design: generate, design_seed: 21}
  - {name: c2, field_id: 9202, ra: 61.0, dec: -45.0, position_angle: 26.0, start: next,
     exposure_s: 60, n_exposures: 1, design: generate, design_seed: 22}
  - {name: c3, field_id: 9203, ra: 64.0, dec: -20.0, position_angle: 39.0, start: next,
     exposure_s: 60, n_exposures: 1, design: generate, design_seed: 23}
  - {name: c4, field_id: 9204, ra: 67.0, dec: -60.0, position_angle: 52.0, start: next,
     exposure_s: 60, n_exposures: 1, design: generate, design_seed: 24}
  - {name: c5, field_id: 9205, ra: 70.0, dec: -10.0, position_angle: 65.0, start: next,
     exposure_s: 60, n_exposures: 1, design: generate, design_seed: 25}
  - {name: c6, field_id: 9206, ra: 73.0, dec: -35.0, position_angle: 78.0, start: next,
     exposure_s: 60, n_exposures: 1, design: generate, design_seed: 26}
  - {name: c7, field_id: 9207, ra: 76.0, dec: -50.0, position_angle: 1.0, start: next,
     exposure_s: 60, n_exposures: 1, design: generate, design_seed: 27}
  - {name: c8, field_id: 9208, ra: 79.0, dec: -25.0, position_angle: 14.0, start: next,
     exposure_s: 60, n_exposures: 1, design: generate, design_seed: 28}
robots: {moves: false}   # field changes every minute: no time for the robot moves (~30 s each way); the contract stress test
