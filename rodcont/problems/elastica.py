"""Planar clamped–clamped Euler elastica (K0 = L = 1) under a compressive end load P.

States (θ, m, x, y): θ' = m, m' = −P sin θ + Q cos θ, x' = cos θ, y' = sin θ; clamped at both
ends (θ = 0) with the transverse end reaction Q free, so that symmetric and antisymmetric modes
are both reachable.

References (derived in the docstrings, used by the tests):

* trivial branch: θ'' + P θ = Q with θ(0) = θ(1) = 0, ∫θ = 0 gives the branch points
  P = (2π)² (symmetric mode, Q = 0) and P = (2 x₁)² with tan x₁ = x₁ (antisymmetric mode);
* first buckled branch: the inflexional elastica sin(θ/2) = k sn(√P s, k) with √P = 4 K(k),
  so that Δ/L = 2 − 2 E(k)/K(k), y(1/2) = k / K(k), m(0) = 2 k √P.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

from ..bvp import BVP
from ..rod.model import PLANAR_STATES, planar_rhs


def branch_points() -> tuple[float, float]:
    """The first two branch points of the trivial branch, P₁ = 4π², P₂ = 4 x₁²."""
    x1 = brentq(lambda x: math.tan(x) - x, math.pi + 0.1, 1.5 * math.pi - 1e-9, xtol=1e-15)
    return 4 * math.pi**2, 4 * x1**2


def buckled_reference(P: float) -> dict[str, float]:
    """End shortening, midpoint deflection and end moment of the first buckled mode at P."""
    if P <= 4 * math.pi**2:
        raise ValueError(f"no buckled solution below P = 4π², got P={P}")
    m = brentq(lambda m: 16 * ellipk(m) ** 2 - P, 0.0, 1 - 1e-15, xtol=1e-16, rtol=1e-15)
    k, K, E = math.sqrt(m), ellipk(m), ellipe(m)
    return {
        "end_shortening": 2 - 2 * E / K,
        "midpoint_deflection": k / K,
        "end_moment": 2 * k * math.sqrt(P),
        "k": k,
    }


def _guess(sigma, p):
    sigma = np.asarray(sigma)
    return np.column_stack([0 * sigma, 0 * sigma, sigma, 0 * sigma])


def build(P: float = 0.0) -> BVP:
    prob = BVP("elastica", parameters={"P": P, "Q": 0.0}, free=["Q"])
    prob.add_segment("rod", list(PLANAR_STATES), planar_rhs, length=1.0, guess=_guess)
    prob.add_conditions("clamped", lambda a, b, p: [a["theta"], a["x"], a["y"], b["theta"], b["y"]])
    prob.add_monitor("end_shortening", lambda sol: 1.0 - sol.end("x"))
    prob.add_monitor("midpoint_deflection", lambda sol: sol.at(0.5, "y"))
    prob.add_monitor("end_moment", lambda sol: sol.start("m"))
    return prob
