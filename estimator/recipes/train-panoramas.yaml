# Training panoramas for the shipped four-stage model (SUN360 protocol, Sec. 4.3.1): streets and open fields
# under Preetham, Hosek-Wilkie and Lalonde-Matthews skies; perspective crops are cut from them while training.
scene: {kind: mixed}
sky: {model: random, turbidity: [2.0, 8.0]}
output: {kind: panorama, panorama_width: 512}
image: {samples: 16, denoise: true, normal: false, depth: false, filter_width_px: 1.5}
