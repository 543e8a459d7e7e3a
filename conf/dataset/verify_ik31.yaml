# Verification set for the 3-1 IK: random poses over the ik31_grid domain including the hard
# regions: a quarter of the poses 0.05..0.5 m from a vertical plane of the prism, masses
# log-uniform from 0.01 to 500 kg.
name: verify_ik31
kind: random
problem: ik
robot: cdpr31
cable: dyneema4
seed: 0
size: 1000
xy_margin: 0.1                   # m, the rest of the poses (as ik31_grid)
near_plane_share: 0.25
near_plane_distance: [0.05, 0.5] # m
z_range: [-20.0, -6.0]           # m
M_range: [0.01, 500.0]           # kg
M_log: true
