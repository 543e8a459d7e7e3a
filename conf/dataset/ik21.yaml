# Paper V.A: IK training set of the 2-1 robot, d = 10 m (the paper: 8,558 pairs (M, X)).
# Poses: 48 x in [x_min, d - x_min] times 17 z in [-d/2, -1]; per pose 12 masses log-spaced
# from mass_min up to (excluding) the pose's mass limit. Poses near x = d/2, whose limit is not
# above mass_min, give no rows: 714 poses x 12 = 8,568 rows.
name: ik21
kind: ik21
problem: ik
robot: cdpr21
cable: dyneema4
d: 10.0          # m
x_min: 0.2       # m
n_x: 48
n_z: 17
n_masses: 12
mass_min: 0.1    # kg
