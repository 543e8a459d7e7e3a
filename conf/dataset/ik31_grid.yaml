# Paper VI.A: IK training set of the 3-1 robot (the paper: 1616 base poses x 11 masses = 17,776).
# xy: triangular lattice with 19 steps per side of the anchor triangle shrunk 0.1 m inside the
# vertical planes of the prism: 210 points (the paper: 202), so 210 x 8 z x 11 M = 18,480 rows.
# The 0.1 m margin gives L0_3 up to 633 m (the paper: 1271 m) and keeps 72.6 % of the rows
# under the lowest-point filter (the paper: 74.0 %).
name: ik31_grid
kind: ik31_grid
problem: ik
robot: cdpr31
cable: dyneema4
xy_divisions: 19
xy_margin: 0.1               # m
z_range: [-20.0, -6.0, 2.0]  # m: first, last, step
M_range: [1.0, 101.0, 10.0]  # kg
