# The four-stage network fine-tuned on realistic training data (`make finetune-v2`): the first shipped network
# (estimator/assets/v1/sunnet-compact.onnx, rebuilt in torch with its BatchNorms recalibrated on the new
# crops) trained on 64x64 crops of the 1650 panoramas of train-panoramas-v2.yaml, every 11th (150) held back
# for early stopping and the best epoch only. The from-scratch run (train-compact-v2.yaml) tied the shipped
# network on validation after 28 min, better on low suns and worse on high ones; starting from the shipped
# weights keeps what they know. A third of train-compact-v2's peak learning rate, 12 epochs of 200 steps:
# about 2 min an epoch at the 114 crops/s this 2-core CPU gave on 2026-12-17, 4.2 min at 51 crops/s on the
# slow day before (the budget below lets the one-cycle schedule finish; a cut run continues with --resume).
model: compact
batch_size: 64
crops_per_frame: 4
lr: 0.0003
epochs: 12
steps_per_epoch: 200
patience: 6
max_minutes: 60
val_every: 11
init_from: estimator/assets/v1/sunnet-compact.onnx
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
