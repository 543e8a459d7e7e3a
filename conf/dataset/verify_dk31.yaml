# Verification set for the 3-1 DK: L0_i and M uniform on the dk31_grid ranges, same filter.
name: verify_dk31
kind: random
problem: dk
robot: cdpr31
cable: dyneema4
seed: 0
size: 1000
L0_range: [1.0, 31.0]   # m
M_range: [1.0, 101.0]   # kg
filter_tension: true
