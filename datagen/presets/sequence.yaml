# Chapter 4 sequences: camera paths (driving, panning, orbit) under one sun, with poses.json.
scene: {kind: realistic}
output: {kind: sequence, frames: 8, path: random}
image: {width: 320, height: 240, samples: 16, denoise: true, normal: false, depth: false, filter_width_px: 1.5}
