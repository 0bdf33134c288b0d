# Held-back evaluation sequences (another seed than training): 8 frames along driving, pan and orbit paths.
scene: {kind: mixed}
sky: {model: random, turbidity: [2.0, 8.0]}
output: {kind: sequence, frames: 8, path: random}
image: {width: 320, height: 240, samples: 16, denoise: true, normal: false, depth: false, filter_width_px: 1.5}
