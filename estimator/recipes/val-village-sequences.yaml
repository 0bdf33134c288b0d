# Walks down the held-out village family (a narrow lane between terraced houses, most of the sky cut off by
# the eaves) under Blender's physically based MULTIPLE_SCATTERING sky: eight frames forward with gentle turns,
# a third turned to have the sun inside the frame (sun_in_view: inside the field of view, where a roof may
# still hide it; such a walk may look across the lane or back up it). Neither family of the validation (park, village) is ever trained on.
# Validation seeds 73000+; test walks: 93000+ (scored once for the release that introduced the family).
scene: {kind: village}
sky: {model: multiple_scattering, turbidity: [2.0, 8.0], cloud_probability: 0.5, cloud_coverage: [0.1, 0.7]}
sun: {elevation_deg: [3.0, 70.0], low_probability: 0.4, low_elevation_deg: [1.0, 15.0]}
camera: {pitch_deg: [-5.0, 12.0], sun_in_view_probability: 0.33, clearance_m: 0.5}
output: {kind: sequence, frames: 8, path: driving}
image: {width: 320, height: 240, samples: 16, denoise: true, normal: false, depth: false, filter_width_px: 1.5}
pipeline: {per_sequence: true, tone: [gamma, log, aces], vignette: [0.0, 0.35], bloom: [0.002, 0.02], exposure_key: [0.08, 0.3], white_balance: [0.85, 1.15]}
