# L0 gradient minimisation: flattens regions and keeps their boundaries (classical default).
_target_: stages.simplify.L0Simplifier
lambdas: [0.005, 0.01, 0.02, 0.04]
kappa: 2.0
