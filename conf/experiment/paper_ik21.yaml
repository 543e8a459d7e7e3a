# @package _global_
# The paper's 2-1 IK study (V.A): d = 10 m, M below the pose's mass limit, 9 NNs of the full
# IK set (conf/space/paper_ik21.yaml), 200 neurons, 1500 epochs, batch 90, 2000 verification
# samples (as the paper).
#   cdpr sweep -m experiment=paper_ik21 && cdpr synth results/paper_ik21 --heldout-size 20000
defaults:
  - override /dataset: ik21
  - override /dataset@verify: verify_ik21
  - override /model: paper
  - override /space: paper_ik21

name: paper_ik21
bundle_size: 3
verify:
  size: 2000
# the paper's plain Newton (the default, interior Newton, is ours: solvers.newton.NewtonOptions)
newton:
  interior: null
