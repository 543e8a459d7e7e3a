# 1-2 layers x {relu, tanh}, every ordered combination (6) x 2 formulations = 12 models.
layers: [1, 2]
activations: [relu, tanh]
mode: product
formulations: [Fx1_Fz1_Fz2, Fx2_Fz1_Fz2]
seeds: [0]
