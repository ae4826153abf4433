"""membrane-fem: FEniCSx surface-Stokes dynamics of lipid vesicles under osmotic shock.

Units: R = kappa_b = mu = 1; time t_c = mu R^2 / kappa_b; Gamma = [p] R^3 / (16 pi kappa_b).
"""

__version__ = "0.1.0"
