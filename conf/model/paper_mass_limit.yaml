# The paper's mass-limit training settings (V.A.2): 200 neurons, 3000 epochs, batch 90, Adam, MSE.
# (The learning rate is not stated: Adam's default 1e-3.)
width: 200
epochs: 3000
batch_size: 90
lr: 0.001
device: cpu
