# @package _global_
# paper_ik21 scaled down: every second row of the ik21 grid (4,284 of 8,568), 96 neurons,
# 60 epochs (the paper: 8,558 samples, 200 neurons; its epochs for this study are not stated).
defaults:
  - paper_ik21
  - _self_

name: paper_ik21_small
dataset:
  subsample: 2
model:
  width: 96
  epochs: 60
