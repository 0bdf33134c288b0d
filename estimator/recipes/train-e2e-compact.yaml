# The end-to-end model's training run on this 2-core CPU (see `make model-e2e`): compact config (the four-stage
# compact trunk, started from the shipped four-stage run's weights, and a 4-layer Transformer of width 192),
# 8 frames x 4 crops per sequence cut from the training panoramas, panning over arcs of 30 to 360 deg (footage
# rarely turns all the way round), L_light = L_sun + L_param plus 0.3 x L_sun on every token's own estimate.
model: compact
frames: 8
crops_per_frame: 4
batch_size: 8
lr: 0.0005
backbone_lr: 0.0001
epochs: 18
steps_per_epoch: 60
patience: 6
max_minutes: 45
init_backbone: runs/sunnet-compact/best.pt
freeze_backbone_epochs: 2
yaw_span_deg: [30, 360]
token_loss: 0.3
