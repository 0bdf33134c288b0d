# Chapter 3 "primitive" triplets: random primitives on a ground plane.
scene: {kind: primitive}
output: {kind: triplet}
