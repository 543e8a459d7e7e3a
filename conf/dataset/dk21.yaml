# Paper V.B: DK training set of the 2-1 robot, nylon 5 mm, d = 20 m, L0 <= 1.6 d (the paper:
# 4,400 samples): L0_1, L0_2 on 1..32 m step 1 x 5 masses on 1..50 kg; kept: an admissible
# equilibrium with every tension at most the cable's rated load.
name: dk21
kind: dk21
problem: dk
robot: cdpr21
cable: nylon5
d: 20.0                       # m
L0_range: [1.0, 32.0, 1.0]    # m
M_range: [1.0, 50.0, 12.25]   # kg
filter_tension: true
