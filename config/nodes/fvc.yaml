# FVC node: fits each Fibre Viewing Camera image (similarity from the outer fiducials, 13-term
# Zhao-Burge field, matching at 10 / 2.5 / 0.5 mm) and computes the robots' correction.
# pixel_scale (mm/px), rotation (deg), centre_x/centre_y (px), reflect: the camera as designed
# (the first fit's starting guess; the simulated camera's fvc_camera.yaml has the same).
# target_p90_um: the loop stops when the 90th percentile offset of the assigned robots is within
# it (SDSS-V: 30 um); max_images: images per configuration (2 = one correction); gain, clip_deg
# (per arm, deg), dead_band_um: the correction (SDSS-V: 1, 15, 5); remove_turbulence: subtract
# the smooth field seen on the fiducials.
/**:
  ros__parameters:
    site: APO
    pixel_scale: 0.12
    rotation: 0.5
    centre_x: 3000.0
    centre_y: 3000.0
    reflect: false
    target_p90_um: 30.0
    max_images: 2
    gain: 1.0
    clip_deg: 15.0
    dead_band_um: 5.0
    remove_turbulence: true
