# Short walks (4 frames, datagen's driving path) through the training scene families under the training skies,
# with their shading passes: the labels of the cast-shadows cue's edge classifier (an edge of the image that is
# an edge of the shading too is a shadow's or a fold's; one the shading lacks is the albedo's: a kerb, a road's
# edge, a path through grass). `make shadow-edges` renders seeds 95000+ and fits it (estimator/shadow_edges.py);
# no validation or test footage (the park family, Blender's MULTIPLE_SCATTERING sky) is used.
scene: {kind: varied, albedo_model: measured, texture_probability: 0.7}
sun:
  elevation_deg: [3.0, 70.0]
  low_probability: 0.4
  low_elevation_deg: [1.0, 15.0]
  angle_deg: [0.5, 2.0]
  behind_cloud_probability: 0.3
sky:
  model: random
  random_models: [preetham, hosek_wilkie, lm, single_scattering]
  turbidity: [2.0, 8.0]
  cloud_probability: 0.5
  cloud_coverage: [0.05, 0.6]
camera: {height_m: [1.4, 2.0], clearance_m: 1.0, pitch_deg: [-12.0, 8.0]}
output: {kind: sequence, frames: 4, path: driving}
image: {width: 320, height: 240, samples: 8, denoise: true, denoise_quality: fast, normal: true, depth: false,
        filter_width_px: 1.5, world_map_resolution: 256}
pipeline: {per_sequence: true, tone: [gamma, log, aces], vignette: [0.0, 0.35], bloom: [0.002, 0.02], exposure_key: [0.08, 0.3], white_balance: [0.85, 1.15]}
