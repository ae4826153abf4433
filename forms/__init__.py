"""Pure-UFL forms of membrane-fem, one physical term per module.

Sign convention: every ``*_force`` form returns the first variation dE[w] of its energy in the
direction of a virtual displacement ``w`` (the *negative* virtual work of the force); the momentum
equation is  D(v, w) - int lambda div_G w + sum_terms dE[w] = 0. Units: R = kappa_b = mu = 1.
"""
