# @package _global_
# paper_mass_limit scaled down to minutes on 2 cores: the 20 NNs with one activation for all
# layers (2..5 layers x 5 functions; they include the paper's two best, 2 x Softplus and
# 5 x CELU), 200 neurons as the paper, 800 epochs (the paper: 3,900 NNs, 3000 epochs).
defaults:
  - paper_mass_limit
  - _self_

name: paper_mass_limit_small
bundle_size: 5
space:
  mode: same
model:
  width: 200
  epochs: 800
