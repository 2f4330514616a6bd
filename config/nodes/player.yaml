# Player (fps-replay) takes its options on the command line (see fps_coords/nodes/player.py);
# this file exists so the launcher's --params-file convention holds for it too.
/**:
  ros__parameters:
    use_sim_time: false
