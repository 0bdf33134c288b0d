# The shipped intrinsic model (intrinsic/assets/intrinsic-compact.onnx, docs/results.md): compact U-Net
# (128x128), linear EXR inputs, Eq. 3.1 + Eq. 3.2, inputs and targets clipped at 4.0, half of the triplets
# mirrored; constant AdamW 1e-3, so a run stopped by its budget and resumed with a larger one is the same run.
# 20 minutes of training on 2 cores (`make intrinsic`; `benchmarks/intrinsic_ablations.py` trains its variants
# from this recipe for 10 minutes each, and the baseline variant resumed to 20 minutes is the shipped model).
#   sunlit train intrinsic intrinsic/recipes/train-compact.yaml --data DATA/tri-prim DATA/tri-real --out runs/intrinsic-compact
model: compact
input: linear
batch_size: 4
lr: 0.001
epochs: 40
patience: 8
max_minutes: 20
clip: 4.0
flip: 0.5
