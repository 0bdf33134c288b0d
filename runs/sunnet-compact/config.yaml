train_single:
  model: compact
  batch_size: 64
  crops_per_frame: 4
  lr: 0.001
  weight_decay: 0.0001
  epochs: 24
  steps_per_epoch: 200
  patience: 6
  max_minutes: 42.0
  seed: 0
  threads: 0
  work_width: 160
  crop_frac: [0.35, 0.7]
  hfov_deg: [50.0, 80.0]
  pitch_deg: [-10.0, 10.0]
  aspect: [1.333, 1.5, 1.778]
  flip: true
  val_every: 10
  val_frames: 8
  pipeline:
    enabled: true
    exposure_key: [0.1, 0.22]
    white_balance: [0.92, 1.08]
    tone: [srgb, filmic, reinhard]
    blur_sigma_px: [0.0, 0.8]
    shot_noise: [0.0, 0.01]
    read_noise: [0.0, 0.004]
    jpeg_quality: [60, 95]
data: [/work/data/train-pano, /work/data/train-pano-clouds]
