# Verification set for the mass limit (the paper: 1000 samples): d uniform, x_min / d
# log-uniform on the mass_limit21 ranges.
name: verify_mass_limit21
kind: random
problem: mass_limit
robot: cdpr21
cable: dyneema4
seed: 0
size: 1000
d_range: [2.2, 20.0]        # m
x_min_ratio: [0.01, 0.2]
