# @package _global_
# A quick sweep for tests and checks: 12 tiny models in 12 jobs on a subsampled 3-1 IK grid,
# scored on 200 random verification poses. Under a minute on 2 cores.
defaults:
  - override /dataset: ik31_grid
  - override /dataset@verify: verify_ik31
  - override /model: smoke
  - override /space: smoke

name: smoke
bundle_size: 1
dataset:
  subsample: 25
verify:
  size: 200
