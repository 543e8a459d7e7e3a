# The demo's space: the paper's DK space cut to 2 and 3 layers: {2, 3} x {ReLU, LeakyReLU, CELU}
# (one activation for all layers) x the two formulations = 12 models.
layers: [2, 3]
activations: [relu, leaky_relu, celu]
mode: same
formulations: [Fx1_Fz1_Fz2, Fx2_Fz1_Fz2]
seeds: [0]
