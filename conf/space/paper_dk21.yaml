# The paper's 2-1 DK space (V.B): 4 and 6 layers x {ReLU, CELU} (one activation for all layers),
# predicting the full DK set (x, z, Fx_1, Fx_2, Fz_1, Fz_2) = 4 models.
layers: [4, 6]
activations: [relu, celu]
mode: same
formulations: [full]
seeds: [0]
