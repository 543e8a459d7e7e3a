# @package _global_
# The paper's 3-1 DK study (VI.B): the L0 grid, 9 + 9 NNs of its two formulations
# (2-4 layers x {ReLU, LeakyReLU, CELU}), 200 neurons, 1500 epochs, batch 90, 1000 verification
# samples; the strategy is checked on 10,000 fresh ones.
#   cdpr sweep -m experiment=paper_dk31 && cdpr synth results/paper_dk31 --heldout-size 10000
defaults:
  - override /dataset: dk31_grid
  - override /dataset@verify: verify_dk31
  - override /model: paper
  - override /space: paper_ik

name: paper_dk31
bundle_size: 3
# the paper's plain Newton (the default, interior Newton, is ours: solvers.newton.NewtonOptions)
newton:
  interior: null
