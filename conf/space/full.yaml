# The paper's full space (II): 1..6 layers x all ordered combinations of 7 functions = 137,256.
layers: [1, 2, 3, 4, 5, 6]
activations: [relu, leaky_relu, celu, elu, softplus, tanh, sigmoid]
mode: product
formulations: [full]
seeds: [0]
