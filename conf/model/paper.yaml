# The paper's training settings (section II, VI): 200 neurons, 1500 epochs, batch 90, Adam.
width: 200
epochs: 1500
batch_size: 90
lr: 0.001
device: cpu
