train_single:
  model: compact
  batch_size: 64
  crops_per_frame: 4
  lr: 0.001
  weight_decay: 0.0001
  epochs: 20
  steps_per_epoch: 200
  patience: 6
  max_minutes: 32.0
  seed: 0
  threads: 0
  device: auto
  workers: 0
  work_width: 160
  crop_frac: [0.35, 0.7]
  hfov_deg: [50.0, 80.0]
  pitch_deg: [-10.0, 10.0]
  aspect: [1.333, 1.5, 1.778]
  flip: true
  val_every: 11
  val_frames: 8
  pipeline:
    enabled: true
    exposure_key: [0.07, 0.3]
    white_balance: [0.88, 1.12]
    tone: [srgb, filmic, reinhard, gamma, log, aces]
    vignette: [0.0, 0.4]
    bloom: [0.0, 0.03]
    per_sequence: false
    blur_sigma_px: [0.0, 1.0]
    shot_noise: [0.0, 0.015]
    read_noise: [0.0, 0.005]
    jpeg_quality: [50, 95]
data: [/work/main/data/train-pano-v2]
