# @package _global_
# The paper's second 3-1 IK training set (VI.A): ik31_grid without the rows where a cable point
# lies below z_B - 1 m; same 18 NNs, settings and verification set as paper_ik31.
#   cdpr sweep -m experiment=paper_ik31_lowfilter && cdpr synth results/paper_ik31_lowfilter --heldout-size 20000
defaults:
  - paper_ik31
  - override /dataset: ik31_grid_lowfilter
  - _self_

name: paper_ik31_lowfilter
