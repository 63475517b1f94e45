"""The stability bound docs/control.md predicts, for the stability study's figure.

One task component of the RAC loop is a ZOH double integrator whose acceleration is κ times
the commanded one (κ: nominal to true inertia along a mode); with Jacobi coupling the command
acts one sample late. The loop is stable while the spectral radius of its one-sample map is
below 1: `critical_kappa(λ, γ, delayed)` is the κ where it reaches 1. The plant's κ for an
added-mass scale comes from the generalised eigenvalues of the nominal and the true mass
matrices (`kappa_range`), which needs `uvms`: it is imported only when asked, in the client
process, which runs no FMU.
"""

import numpy as np


def spectral_radius(kappa, lam, gam, delayed):
    """Of the one-sample map of one task component, T = 1 (the law's (14), (15))."""
    n = 4 if delayed else 3

    def step(s):
        x, v, e_prev = s[:3]
        e = -x
        a = kappa * (gam * e - gam * e_prev + lam * (gam * e_prev - v))
        acting = s[3] if delayed else a
        new = [x + v + acting / 2, v + acting, e]
        return np.array(new + [a] if delayed else new)

    A = np.column_stack([step(e) for e in np.eye(n)])
    return float(max(abs(np.linalg.eigvals(A))))


def critical_kappa(lam, gam, delayed, high=16.0):
    """The smallest κ > 0 at which the loop stops being stable (bisection), or inf."""
    if spectral_radius(high, lam, gam, delayed) < 1.0:
        return float("inf")
    low = 1e-6
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if spectral_radius(mid, lam, gam, delayed) < 1.0 else (low, mid)
    return 0.5 * (low + high)


def kappa_range(added_mass_scales, robot="paper"):
    """{scale: (κ_min, κ_max)}: nominal (added mass ×1) against the plant with added mass ×scale,
    at the robot's home pose."""
    import scipy.linalg
    import uvms
    description = uvms.load_robot(robot)

    def mass_matrix(scale):
        model = uvms.Model(description, uvms.Environment(added_mass_scale=scale))
        q = np.zeros(model.nq)
        q[3] = 1.0
        q[7:] = np.concatenate([arm.home for arm in model.robot.arms])
        return uvms.mass_matrix(model, uvms.Data(model), q).copy()

    nominal = mass_matrix(1.0)
    ranges = {}
    for scale in added_mass_scales:
        kappa = scipy.linalg.eigh(nominal, mass_matrix(scale), eigvals_only=True)
        ranges[scale] = (float(kappa.min()), float(kappa.max()))
    return ranges


def critical_added_mass(lam, gam, delayed, scales):
    """The added-mass scale below which κ_max exceeds the critical κ (None if none in `scales`'s
    span): interpolated on κ_max over a fine grid of the span."""
    limit = critical_kappa(lam, gam, delayed)
    grid = np.linspace(min(scales), max(scales), 60)
    kmax = np.array([k[1] for k in kappa_range(grid).values()])       # falls as the scale grows
    if not kmax[0] > limit:
        return None
    if kmax[-1] > limit:
        return float(grid[-1])
    return float(np.interp(limit, kmax[::-1], grid[::-1]))
