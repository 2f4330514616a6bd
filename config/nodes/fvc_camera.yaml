# Simulated Fibre Viewing Camera: one image at the end of every unfold and correction move.
# pixel_scale (mm/px), rotation (deg), centre_x/centre_y (px), reflect: the camera as designed;
# scale_error, rotation_error (deg): how the real one differs; flexure_mm: shift per image (RMS
# per axis); centroid_noise_um: 2-D RMS at the wok; dark_fraction: metrology fibres dark per
# image; dark_ids: robots always dark (0 = none); n_spurious: stray spots per image;
# turbulence_um (2-D RMS, 0 = off) and turbulence_length (mm): dome turbulence, new every image.
/**:
  ros__parameters:
    site: APO
    seed: 0
    pixel_scale: 0.12
    rotation: 0.5
    centre_x: 3000.0
    centre_y: 3000.0
    reflect: false
    scale_error: 0.002
    rotation_error: 0.1
    flexure_mm: 0.3
    centroid_noise_um: 3.0
    dark_fraction: 0.01
    dark_ids: [0]
    n_spurious: 3
    turbulence_um: 0.0
    turbulence_length: 100.0
