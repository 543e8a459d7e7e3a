# The demo's models: smaller and shorter-trained than the paper's (200 neurons, 1500 epochs)
# so the whole pipeline fits in minutes on 2 cores.
width: 128
epochs: 240
batch_size: 128
lr: 0.002
device: cpu
