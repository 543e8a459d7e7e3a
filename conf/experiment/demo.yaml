# @package _global_
# The main job (`make demo`): the 3-1 DK, where Newton from S_r fails on most rows.
# 12 models in 4 jobs on every second row of the paper's L0 grid, scored on 1000 random DK
# problems (the paper's verification size).
defaults:
  - override /dataset: dk31_grid
  - override /dataset@verify: verify_dk31
  - override /model: demo
  - override /space: demo

name: demo
bundle_size: 3
dataset:
  subsample: 2
verify:
  size: 1000
