# The shipped four-stage network's second training run (`make models`): compact SunNet, 64x64 crops cut from
# 160-pixel-wide frames of the 1650 panoramas of train-panoramas-v2.yaml. Every 11th panorama (150) is the
# validation split: early stopping and best epoch, nothing else. The camera response is widened to what real
# cameras do: six tone curves (log and ACES included), vignetting, lens bloom around the sun, exposure from
# dark to bright, stronger blur and JPEG. 20 epochs of 200 steps, about 28 minutes on the 2-core CPU (the
# one-cycle schedule is sized to finish, not cut by the time budget).
model: compact
batch_size: 64
crops_per_frame: 4
lr: 0.001
epochs: 20
steps_per_epoch: 200
patience: 6
max_minutes: 32
val_every: 11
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
