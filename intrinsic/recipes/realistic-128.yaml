# Chapter 3 realistic triplets at 128x128 (the paper renders 288x288: --preset realistic).
scene: {kind: realistic}
output: {kind: triplet}
image: {width: 128, height: 128, samples: 32}
