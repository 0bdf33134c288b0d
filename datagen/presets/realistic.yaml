# Chapter 3 "realistic" triplets: procedural streets, buildings, cars, trees on uneven terrain.
scene: {kind: realistic}
output: {kind: triplet}
