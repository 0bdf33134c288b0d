# Chapter 4 panoramas (SUN360 protocol): equirectangular renders to cut perspective crops from.
scene: {kind: realistic}
output: {kind: panorama, panorama_width: 1024}
image: {samples: 16, denoise: true, normal: false, depth: false, filter_width_px: 1.5}
