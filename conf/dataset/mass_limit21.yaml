# Paper V.A.2: mass limit M_l(d, x_min) of the 2-1 robot (the paper: 865 samples, d in
# [0.2, 20] m). d > 2 m leaves a non-empty workspace z in [-d/2, -1]: 173 values of d evenly
# on [2.2, 20] m times 5 values of x_min / d log-spaced on [0.01, 0.2] = 865 rows.
name: mass_limit21
kind: mass_limit21
problem: mass_limit
robot: cdpr21
cable: dyneema4
d_range: [2.2, 20.0]        # m
x_min_ratio: [0.01, 0.2]
n_d: 173
n_ratio: 5
