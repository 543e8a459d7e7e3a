# Nylon, 5 mm: E as in the paper (section V.B). The paper gives no linear density:
# mu = rho * pi * (d/2)^2 with rho = 1140 kg/m^3 (polyamide 6.6) -> 0.02238 kg/m.
name: nylon5
diameter: 0.005      # m
E: 2.7e+9             # N/m^2
mu: 0.02238          # kg/m
rated_load: 2000.0   # N, ~ 4 % strain; nylon 5 mm rope breaks near 5 kN
