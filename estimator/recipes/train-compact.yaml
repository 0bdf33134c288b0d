# The shipped model's training run on this 2-core CPU (see `make model`): compact SunNet, 64x64 crops cut
# from 160-pixel-wide frames, AdamW with a one-cycle schedule, early stopping on the held-back panoramas.
model: compact
batch_size: 64
crops_per_frame: 4
lr: 0.001
epochs: 24
steps_per_epoch: 200
patience: 6
max_minutes: 42
