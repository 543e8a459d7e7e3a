# Verification set for the 2-1 DK: L0_i and M uniform on the dk21 ranges, same filter.
name: verify_dk21
kind: random
problem: dk
robot: cdpr21
cable: nylon5
d: 20.0                # m
seed: 0
size: 1000
L0_range: [1.0, 32.0]  # m
M_range: [1.0, 50.0]   # kg
filter_tension: true
