# @package _global_
# The paper's 3-1 IK study (VI.A): its training grid, 18 NNs (2-4 layers x {ReLU, LeakyReLU,
# CELU} x 2 formulations), 200 neurons, 1500 epochs, batch 90, 1000 verification poses.
#   cdpr sweep -m experiment=paper_ik31 && cdpr synth results/paper_ik31 --heldout-size 20000
defaults:
  - override /dataset: ik31_grid
  - override /dataset@verify: verify_ik31
  - override /model: paper
  - override /space: paper_ik

name: paper_ik31
bundle_size: 3
# the paper's plain Newton (the default, interior Newton, is ours: solvers.newton.NewtonOptions)
newton:
  interior: null
