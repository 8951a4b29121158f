# Bilateral filter: (diameter, sigma_color, sigma_space) = (10+5n, 100+50n, 100+50n), n = 0..3.
_target_: stages.simplify.BilateralSimplifier
diameters: [10, 15, 20, 25]
sigma_color: [100, 150, 200, 250]
sigma_space: [100, 150, 200, 250]
