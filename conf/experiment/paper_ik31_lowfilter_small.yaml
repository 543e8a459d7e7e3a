# @package _global_
# paper_ik31_lowfilter scaled down as paper_ik31_small: every 4th grid row before the filter,
# 96 neurons, 60 epochs.
defaults:
  - paper_ik31_lowfilter
  - _self_

name: paper_ik31_lowfilter_small
dataset:
  subsample: 4
model:
  width: 96
  epochs: 60
