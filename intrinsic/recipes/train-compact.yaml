# The Chapter 3 run on this CPU (docs/results.md): compact U-Net (128x128), linear EXR inputs, Eq. 3.1 + Eq. 3.2,
# inputs and targets clipped at 4.0, half of the triplets mirrored. 65 minutes of training on 2 cores.
#   sunlit train intrinsic intrinsic/recipes/train-compact.yaml --data DATA/tri-prim DATA/tri-real --out runs/intrinsic-compact
model: compact
input: linear
batch_size: 4
lr: 0.001
epochs: 40
patience: 8
max_minutes: 65
clip: 4.0
flip: 0.5
