# @package _global_
# paper_ik31 scaled down: every 4th row of the grid (4,620 of 18,480), 96 neurons, 60 epochs
# (the paper: 17,776 samples, 200 neurons, 1500 epochs).
defaults:
  - paper_ik31
  - _self_

name: paper_ik31_small
dataset:
  subsample: 4
model:
  width: 96
  epochs: 60
