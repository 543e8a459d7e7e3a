# @package _global_
# The paper's 2-1 mass-limit study (V.A.2): M_l(d, x_min) from 865 samples, every ordered
# combination of {ReLU, LeakyReLU, CELU, Softplus, ELU} on 2..5 layers (3,900 NNs), 200 neurons,
# 3000 epochs, batch 90; scored on 1000 random (d, x_min): % errors on M_l, then Newton on S_M
# from the NN's M at the pose where M_l is attained (sweep.score.score_mass_limit).
#   cdpr sweep -m experiment=paper_mass_limit
defaults:
  - override /dataset: mass_limit21
  - override /dataset@verify: verify_mass_limit21
  - override /model: paper_mass_limit
  - override /space: paper_mass_limit

name: paper_mass_limit
bundle_size: 25
objective: mape_M_l
# the paper's plain Newton (the default, interior Newton, is ours: solvers.newton.NewtonOptions)
newton:
  interior: null
