# Tiny models for tests and quick checks.
width: 16
epochs: 5
batch_size: 64
lr: 0.003
device: cpu
