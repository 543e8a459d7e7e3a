# @package _global_
# paper_dk21 scaled down: 96 neurons, 100 epochs (the paper: 164 neurons, epochs not stated).
defaults:
  - paper_dk21
  - _self_

name: paper_dk21_small
model:
  width: 96
  epochs: 100
