# The 2-1 IK space (V.A). The paper predicts the full IK set (L0_1, L0_2, Fx_1, Fx_2, Fz_1, Fz_2)
# but does not name the architecture of its NN: we use its 3-1 space, 2, 3, 4 layers x one
# activation in {ReLU, LeakyReLU, CELU}, on the full formulation = 9 models.
layers: [2, 3, 4]
activations: [relu, leaky_relu, celu]
mode: same
formulations: [full]
seeds: [0]
