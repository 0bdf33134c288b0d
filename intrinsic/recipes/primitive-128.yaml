# Chapter 3 triplets at the compact model's 128x128 input (the paper renders 288x288: --preset primitive).
scene: {kind: primitive}
output: {kind: triplet}
image: {width: 128, height: 128, samples: 32}
