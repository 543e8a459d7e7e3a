# @package _global_
# The paper's 3-1 DK study (VI.B): the L0 grid, 9 + 9 NNs of its two formulations.
defaults:
  - override /dataset: dk31_grid
  - override /dataset@verify: verify_dk31
  - override /model: paper
  - override /space: paper_ik

name: paper_dk31
bundle_size: 3
