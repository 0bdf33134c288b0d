"""The intrinsic-decomposition experiment of Chapter 3: a U-Net that splits an image into albedo and shading,
with a 3-layer MLP on its deepest features regressing the sun direction, trained as a Siamese triplet."""
