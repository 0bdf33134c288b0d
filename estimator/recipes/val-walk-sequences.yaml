# Walks through the held-out park family under Blender's physically based MULTIPLE_SCATTERING sky: eight frames
# forward with gentle turns (datagen's driving path at walking steps), the sun in frame in at most a third.
# Validation seeds 72000+; test walks: TEST_SEED + 500 (82500+ to 96500+ were scored once each for issue #29).
# A walk's sun_in_view: a frame holds the sun and nothing of the scene hides it (poses.json, per frame sun_visible).
scene: {kind: park}
sky: {model: multiple_scattering, turbidity: [2.0, 8.0], cloud_probability: 0.5, cloud_coverage: [0.1, 0.7]}
sun: {elevation_deg: [3.0, 70.0], low_probability: 0.4, low_elevation_deg: [1.0, 15.0]}
camera: {pitch_deg: [-5.0, 12.0], sun_in_view_probability: 0.33}
output: {kind: sequence, frames: 8, path: driving}
image: {width: 320, height: 240, samples: 16, denoise: true, normal: false, depth: false, filter_width_px: 1.5}
pipeline: {per_sequence: true, tone: [gamma, log, aces], vignette: [0.0, 0.35], bloom: [0.002, 0.02], exposure_key: [0.08, 0.3], white_balance: [0.85, 1.15]}
