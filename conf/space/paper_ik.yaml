# The paper's 3-1 IK/DK space (VI): 2, 3, 4 layers x one activation for all layers in
# {ReLU, LeakyReLU, CELU} x its two reduced formulations = 18 models.
layers: [2, 3, 4]
activations: [relu, leaky_relu, celu]
mode: same
formulations: [Fx1_Fz1_Fz2, Fx2_Fz1_Fz2]
seeds: [0]
