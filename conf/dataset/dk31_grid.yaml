# Paper VI.B, set T1: each L0_i on 1..31 m step 2 (4096 triples) x M on 1..101 kg step 10;
# kept: an admissible equilibrium with every tension at most the cable's rated load
# (max_tension unset: rated_load of conf/cable/<cable>.yaml). The paper kept 15,131.
name: dk31_grid
kind: dk31_grid
problem: dk
robot: cdpr31
cable: dyneema4
L0_range: [1.0, 31.0, 2.0]   # m
M_range: [1.0, 101.0, 10.0]  # kg
filter_tension: true
