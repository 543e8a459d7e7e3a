# @package _global_
# The paper's 2-1 DK study (V.B): nylon 5 mm, d = 20 m, L0 <= 1.6 d, M in [1, 50] kg,
# 4 NNs (4 and 6 layers x {ReLU, CELU}), 164 neurons, verified on 499 samples (as the paper).
#   cdpr sweep -m experiment=paper_dk21
defaults:
  - override /dataset: dk21
  - override /dataset@verify: verify_dk21
  - override /model: paper_dk21
  - override /space: paper_dk21

name: paper_dk21
bundle_size: 2
verify:
  size: 499
# the paper's plain Newton (the default, interior Newton, is ours: solvers.newton.NewtonOptions)
newton:
  interior: null
