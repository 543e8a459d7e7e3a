# Paper VI.A, second training set: ik31_grid without the rows where a cable point lies below
# z_B - 1 m (the paper kept 13,155 of 17,776).
name: ik31_grid_lowfilter
kind: ik31_grid
problem: ik
robot: cdpr31
cable: dyneema4
xy_divisions: 19
xy_margin: 0.1               # m
z_range: [-20.0, -6.0, 2.0]  # m
M_range: [1.0, 101.0, 10.0]  # kg
lowest_point_margin: 1.0     # m
