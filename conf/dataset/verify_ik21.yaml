# Verification set for the 2-1 IK: poses uniform over the ik21 domain, masses log-uniform from
# 0.01 kg (below the grid's 0.1 kg: the hard, sagging region) up to the pose's mass limit.
name: verify_ik21
kind: random
problem: ik
robot: cdpr21
cable: dyneema4
d: 10.0          # m
seed: 0
size: 1000
x_min: 0.2       # m
mass_min: 0.01   # kg
