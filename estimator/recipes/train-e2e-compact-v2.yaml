# The shipped end-to-end model's second training run (`make models`, after train-compact-v2.yaml, whose
# best.pt starts its trunk): the compact config, 8 frames x 4 crops per sequence cut from the 1650 panoramas
# of train-panoramas-v2.yaml, every 11th panorama (150) held back for validation (early stopping, best epoch),
# panning over arcs of 30 to 360 deg, L_light = L_sun + L_param plus 0.3 x L_sun on every token, and the same
# widened camera response as train-compact-v2.yaml. 16 epochs of 60 steps, about 28 minutes on the 2-core
# CPU.
model: compact
frames: 8
crops_per_frame: 4
batch_size: 8
lr: 0.0005
backbone_lr: 0.0001
epochs: 16
steps_per_epoch: 60
patience: 6
max_minutes: 32
val_every: 11
init_backbone: runs/sunnet-compact-v2/best.pt
freeze_backbone_epochs: 2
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
