# The session's Chapter 3 run on this CPU: compact U-Net (128x128), linear EXR inputs, Eq. 3.1 + Eq. 3.2.
model: compact
input: linear
batch_size: 4
lr: 0.001
epochs: 40
patience: 6
max_minutes: 12
