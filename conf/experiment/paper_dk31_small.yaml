# @package _global_
# paper_dk31 scaled down: every 4th row of the L0 grid (before the tension filter), 128 neurons,
# 150 epochs (the paper: 15,131 samples, 200 neurons, 1500 epochs).
defaults:
  - paper_dk31
  - _self_

name: paper_dk31_small
dataset:
  subsample: 4
model:
  width: 128
  epochs: 150
