# The end-to-end model fine-tuned on realistic training data (`make finetune-v2`): the first shipped model
# (estimator/assets/v1/e2e-compact.onnx, rebuilt in torch, its parameter normalisation kept) trained on
# sequences of 8 frames x 4 crops cut from the 1650 panoramas of train-panoramas-v2.yaml, every 11th (150)
# held back for early stopping and the best epoch only; the same arcs, losses and camera response as
# train-e2e-compact-v2.yaml, at lower learning rates and without a frozen start. 12 epochs of 60 steps: 25
# minutes at the 3.4-4.2 sequences/s this 2-core CPU gave on 2026-12-17, 58 minutes at the 1.75 it gave on
# 2026-12-16 (the budget below lets the one-cycle schedule finish; a cut run continues with --resume).
model: compact
frames: 8
crops_per_frame: 4
batch_size: 8
lr: 0.0002
backbone_lr: 0.00005
epochs: 12
steps_per_epoch: 60
patience: 6
max_minutes: 70
val_every: 11
init_from: estimator/assets/v1/e2e-compact.onnx
yaw_span_deg: [30, 360]
token_loss: 0.3
pipeline:
  exposure_key: [0.07, 0.3]
  white_balance: [0.88, 1.12]
  tone: [srgb, filmic, reinhard, gamma, log, aces]
  vignette: [0.0, 0.4]
  bloom: [0.0, 0.03]
  blur_sigma_px: [0.0, 1.0]
  shot_noise: [0.0, 0.015]
  read_noise: [0.0, 0.005]
  jpeg_quality: [50, 95]
