# The paper's mass-limit space (V.A.2): 2..5 layers, every ordered combination of
# {ReLU, LeakyReLU, CELU, Softplus, ELU} (3,900 models; mode: same gives the 20 uniform ones).
layers: [2, 3, 4, 5]
activations: [relu, leaky_relu, celu, softplus, elu]
mode: product
formulations: [full]
seeds: [0]
