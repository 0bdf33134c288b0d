# As train-panoramas.yaml, with a procedural cloud deck over 60 % of the skies (real skies are rarely clear).
scene: {kind: mixed}
sky: {model: random, turbidity: [2.0, 8.0], cloud_probability: 0.6}
output: {kind: panorama, panorama_width: 512}
image: {samples: 16, denoise: true, normal: false, depth: false, filter_width_px: 1.5}
