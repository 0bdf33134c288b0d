# Walks down the held-out village family (a narrow lane between terraced houses, most of the sky cut off by
# the eaves) under Blender's physically based MULTIPLE_SCATTERING sky: eight frames forward with gentle turns,
# clear of every house, post and parked car at every pose. 70 % of the walks are aimed at the sun, which only
# turns those whose view of the sun stays within 50 deg of the lane's direction (datagen.scenes.aim_at_sun), and the
# eaves hide it from many of those: of 100 simulated walks, 40 were aimed and 12 see the sun (poses.json's
# sun_in_view: inside a frame and not hidden by the scene). Neither family of the validation (park, village)
# is ever trained on.
# Validation seeds 73000+; test walks: 93000+ (the previous generator's, spent), then TEST_SEED + 1000.
scene: {kind: village}
sky: {model: multiple_scattering, turbidity: [2.0, 8.0], cloud_probability: 0.5, cloud_coverage: [0.1, 0.7]}
sun: {elevation_deg: [3.0, 70.0], low_probability: 0.4, low_elevation_deg: [1.0, 15.0]}
camera: {pitch_deg: [-5.0, 12.0], sun_in_view_probability: 0.7, clearance_m: 0.5}
output: {kind: sequence, frames: 8, path: driving}
image: {width: 320, height: 240, samples: 16, denoise: true, normal: false, depth: false, filter_width_px: 1.5}
pipeline: {per_sequence: true, tone: [gamma, log, aces], vignette: [0.0, 0.35], bloom: [0.002, 0.02], exposure_key: [0.08, 0.3], white_balance: [0.85, 1.15]}
