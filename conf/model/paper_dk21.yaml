# The paper's 2-1 DK models (V.B): 164 neurons per layer, Adam. The paper does not give the
# epochs, batch size or learning rate of this study: those of its other studies (1500, 90, 1e-3).
width: 164
epochs: 1500
batch_size: 90
lr: 0.001
device: cpu
