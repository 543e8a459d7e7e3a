# Dyneema, 4 mm: E and mu as in the paper (section III).
name: dyneema4
diameter: 0.004      # m
E: 1.0e+11           # N/m^2
mu: 0.079            # kg/m
rated_load: 12000.0  # N, the tension at 1 % strain (EA / 100), used to filter datasets
