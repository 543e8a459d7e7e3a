# Planar 2-1 robot in the x-z plane: A1 = (0, 0), A2 = (d, 0).
name: cdpr21
planar: true
d: 10.0
