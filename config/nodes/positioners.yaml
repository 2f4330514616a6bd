# Simulated positioners (the FPS hardware): execute /fps/robot/trajectory, publish the actual
# angles on /fps/robot/joint_states (rate_hz of sim time while moving) and the true fibre
# positions on /fps/sim/fibres. blind_error_um: fibre RMS of the blind-move error (um);
# correction_error_um: that of a small (correction) move, fibre moved < 1 mm (um); seed:
# its seed; broken_ids: robots that never move (0 = none; give the robot node the same list);
# fold_alpha/fold_beta: where the robots start (deg); rest_rate_hz: joint-state rate when still.
/**:
  ros__parameters:
    site: APO
    seed: 0
    blind_error_um: 50.0
    correction_error_um: 2.5
    broken_ids: [0]
    rate_hz: 10.0
    fold_alpha: 10.0
    fold_beta: 170.0
    rest_rate_hz: 1.0
