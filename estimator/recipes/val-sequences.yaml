# Validation and test footage (recipe choices, fusion weights, confidence, the default method): the held-out
# park scene family under Blender's physically based MULTIPLE_SCATTERING sky (baked once per sequence), which
# no training recipe draws from; clouds on half the skies, 40 % low suns (1 to 15 deg), a third of the paths
# turned to have the sun in view, static and moving cameras, and camera pipelines (gamma, log, ACES curves,
# vignetting, bloom) that the fine-tuning recipes also train with: held out by scene and sky, not by camera.
# Seeds 70000+ are validation. Test splits are scored once per release: 80000+ and 81000+ are spent. Since
# issue #29 the fusion is calibrated and tested on footage cut from panoramas (val-panoramas.yaml) and walks
# (val-walk-sequences.yaml) instead; 82000+ to 96000+ are spent there, the next is 98000+ (make fusion's TEST_SEED).
scene: {kind: park}
sky: {model: multiple_scattering, turbidity: [2.0, 8.0], cloud_probability: 0.5, cloud_coverage: [0.1, 0.7]}
sun: {elevation_deg: [3.0, 70.0], low_probability: 0.4, low_elevation_deg: [1.0, 15.0]}
camera: {pitch_deg: [-5.0, 12.0], sun_in_view_probability: 0.33}
output: {kind: sequence, frames: 8, path: any}
image: {width: 320, height: 240, samples: 16, denoise: true, normal: false, depth: false, filter_width_px: 1.5}
pipeline: {per_sequence: true, tone: [gamma, log, aces], vignette: [0.0, 0.35], bloom: [0.002, 0.02], exposure_key: [0.08, 0.3], white_balance: [0.85, 1.15]}
