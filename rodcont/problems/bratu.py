"""Bratu's problem u'' + λ e^u = 0, u(0) = u(1) = 0 (AUTO demo ``exp``).

Closed form: u(x) = 2 ln(cosh(θ/4) / cosh(θ (x − 1/2)/2)) with θ = √(2λ) cosh(θ/4); the fold is
where θ tanh(θ/4) = 4 (see :func:`fold_lambda`).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from ..bvp import BVP


def fold_theta() -> float:
    """θ* solving θ tanh(θ/4) = 4 (dλ/dθ = 0 of λ(θ) = θ²/(2 cosh²(θ/4)))."""
    return brentq(lambda t: t * math.tanh(t / 4) - 4.0, 1.0, 10.0, xtol=1e-15, rtol=1e-15)


def lambda_of_theta(theta: float) -> float:
    return theta**2 / (2 * math.cosh(theta / 4) ** 2)


def fold_lambda() -> float:
    """The fold of the Bratu branch, λ* = 3.51383071912516…"""
    return lambda_of_theta(fold_theta())


def exact_solution(theta: float, x: np.ndarray) -> np.ndarray:
    return 2 * np.log(np.cosh(theta / 4) / np.cosh(theta * (np.asarray(x) - 0.5) / 2))


def _rhs(s, x, p):
    return [x["v"], -p["lambda"] * ca.exp(x["u"])]


def _guess(sigma, p):
    return np.zeros((len(sigma), 2))


def build(segments: int = 1, lam: float = 0.0) -> BVP:
    """Bratu on [0, 1]; with ``segments > 1`` split into equal segments glued by continuity
    (a test of the multi-segment machinery: the fold must not change)."""
    prob = BVP("bratu", parameters={"lambda": lam})
    names = [f"s{i}" for i in range(segments)] if segments > 1 else ["bratu"]
    for nm in names:
        prob.add_segment(nm, ["u", "v"], _rhs, length=1.0 / segments, guess=_guess)

    def bc(a, b, p):
        g = [a[names[0], "u"], b[names[-1], "u"]]
        for left, right in zip(names[:-1], names[1:], strict=True):
            g += [b[left, "u"] - a[right, "u"], b[left, "v"] - a[right, "v"]]
        return g

    prob.add_conditions("dirichlet+interfaces", bc)
    prob.add_monitor("u_max", lambda sol: float(np.max(sol.nodes("u"))))
    prob.add_monitor("v0", lambda sol: sol.start("v", names[0]))
    return prob
