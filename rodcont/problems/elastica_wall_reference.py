"""Independent references for the clamped–clamped planar elastica below a flat wall ``y = h``.

Nothing here uses rodcont's engine: closed forms with elliptic integrals, each checked by a
scipy shooting code (``solve_ivp`` at ``rtol = 1e-12`` + ``fsolve``) that integrates the whole
rod without assuming symmetry. The derivation is in ``docs/elastica_wall.md``.

Conventions (K0 = L = 1): ``θ' = m, m' = −P sin θ + Q cos θ, x' = cos θ, y' = sin θ``; the
lateral force ``Q`` is piecewise constant and jumps by ``−N`` where the wall pushes the rod
down with a force ``N ≥ 0``. Along every free piece ``H = m²/2 − P cos θ − Q sin θ`` is
constant, i.e. the piece is a pendulum ``ψ'' = −F sin ψ`` in ``ψ = θ − φ`` with
``F cos φ = P, F sin φ = Q``, solved by ``sin(ψ/2) = k sn(√F s + u₀, k)``.

Phases on the first symmetric branch (P increasing):

* ``free``: the inflexional elastica, ``√P = 4K(k)``, midpoint height ``k/K``;
* touch (``CE``): ``k/K(k) = h``;
* ``point``: each half is a pendulum arc from ``ψ = −φ`` through the top ``ψ = α`` back to
  ``ψ = −φ``; ``sin(φ/2) = k sin β``, ``β ∈ [0, π/2]`` (``β = 0`` at the touch);
* point → line (``LC``): ``β = π/2``: the moment at the contact and at the clamps vanish;
* ``line``: each free piece (length ``L = (1 − l)/2``) is a full pendulum period at rest at
  both ends (``m = 0`` at the clamp and at the edge), ``P L² = 16 K² (1 − 2k²)``,
  ``h / L = (2E/K − 1) sin φ`` with ``k = sin(φ/2)``; the flat part carries no force;
* lift-off (``FL``): the flat part is a clamped–clamped Euler column under ``P``; it buckles
  away from the wall (two point contacts, a hanging arch between them) at ``√P l = 2π``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, fsolve
from scipy.special import ellipe, ellipeinc, ellipk, ellipkinc

H_DEFAULT = 0.1
RTOL, ATOL = 1e-12, 1e-14
TWO_PI = 2 * math.pi


def _KE(k: float) -> tuple[float, float]:
    return float(ellipk(k * k)), float(ellipe(k * k))


def _root(f: Callable[[float], float], lo: float, hi: float) -> float:
    return brentq(f, lo, hi, xtol=1e-16, rtol=1e-15, maxiter=200)


def _first_root(f: Callable[[float], float], lo: float, hi: float, n: int = 64) -> float:
    """The smallest root of ``f`` on ``[lo, hi]`` (first sign change on an n-point grid)."""
    grid = np.linspace(lo, hi, n)
    vals = [f(x) for x in grid]
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:], strict=True):
        if fa == 0:
            return float(a)
        if fa * fb < 0:
            return _root(f, a, b)
    raise ValueError(f"no root on [{lo}, {hi}]")


# ------------------------------------------------------------------------------------------
# closed forms
def free(P: float, h: float = H_DEFAULT) -> dict[str, float]:
    """First symmetric buckled mode without contact (valid for ``4π² < P ≤ P_touch``)."""
    if P <= 4 * math.pi**2:
        raise ValueError(f"no buckled solution below P = 4π², got P={P}")
    k = _root(lambda k: 4 * _KE(k)[0] - math.sqrt(P), 0.0, 1 - 1e-15)
    K, E = _KE(k)
    return {
        "P": P,
        "phase": "free",
        "k": k,
        "Q": 0.0,
        "N": 0.0,
        "end_shortening": 2 - 2 * E / K,
        "end_moment": 2 * k * math.sqrt(P),
        "contact_moment": -2 * k * math.sqrt(P),
        "wall_gap": h - k / K,
        "flat_length": 0.0,
    }


def touch(h: float = H_DEFAULT) -> dict[str, float]:
    """The midpoint reaches the wall (CE): ``k / K(k) = h``, ``P = 16 K²``."""
    k = _root(lambda k: k / _KE(k)[0] - h, 1e-300, 0.99)
    K, _ = _KE(k)
    return free(16 * K * K, h) | {"phase": "touch", "wall_gap": 0.0}


def _arc(k: float, beta: float, L: float) -> dict[str, float]:
    """A free piece of length ``L`` from the clamp (θ = 0) to a contact (θ = 0, ψ = −φ at both
    ends) passing once through the top ``ψ = α``: ``sin(φ/2) = k sin β``.

    Returns F, φ, P, Q and the end point (x, y), clamp moment m0 and contact moment mc.
    """
    K, E = _KE(k)
    m = k * k
    Fb, Eb = float(ellipkinc(beta, m)), float(ellipeinc(beta, m))
    phi = 2 * math.asin(k * math.sin(beta))
    rF = 2 * (K + Fb) / L  # √F: u runs from −F(β) to 2K + F(β)
    F = rF * rF
    xi = -L + 4 * (E + Eb) / rF
    eta = 4 * k * math.cos(beta) / rF
    c, s = math.cos(phi), math.sin(phi)
    m0 = 2 * k * rF * math.cos(beta)
    return {
        "F": F,
        "phi": phi,
        "P": F * c,
        "Q": F * s,
        "x": xi * c - eta * s,
        "y": xi * s + eta * c,
        "m0": m0,
        "mc": -m0,
    }


def _point_k(beta: float, h: float, L: float = 0.5) -> float:
    return _first_root(lambda k: _arc(k, beta, L)["y"] - h, 1e-12, 0.9, n=12)


def point_at_beta(beta: float, h: float = H_DEFAULT) -> dict[str, float]:
    """The symmetric point-contact solution with parameter ``β ∈ [0, π/2]``."""
    k = _point_k(beta, h)
    a = _arc(k, beta, 0.5)
    return {
        "P": a["P"],
        "phase": "point",
        "k": k,
        "beta": beta,
        "phi": a["phi"],
        "Q": a["Q"],
        "N": 2 * a["Q"],
        "end_shortening": 1 - 2 * a["x"],
        "end_moment": a["m0"],
        "contact_moment": a["mc"],
        "wall_gap": 0.0,
        "flat_length": 0.0,
        "contact_position": 0.5,
    }


def line_contact_start(h: float = H_DEFAULT) -> dict[str, float]:
    """The point → line transition (LC): the moment at the contact reaches zero (β = π/2)."""
    return point_at_beta(math.pi / 2, h) | {"phase": "LC"}


def point(P: float, h: float = H_DEFAULT) -> dict[str, float]:
    """Point contact at the midpoint, ``P_touch ≤ P ≤ P_LC``."""
    lo, hi = touch(h)["P"], line_contact_start(h)["P"]
    if not lo * (1 - 1e-13) <= P <= hi * (1 + 1e-13):
        raise ValueError(f"point contact needs {lo} <= P <= {hi}, got P={P}")
    target = min(max(P, lo), hi)  # P within rounding of an end
    beta = _root(lambda b: point_at_beta(b, h)["P"] - target, 0.0, math.pi / 2)
    return point_at_beta(beta, h)


def line_at_k(k: float, h: float = H_DEFAULT) -> dict[str, float]:
    """The line-contact solution whose free pieces have modulus ``k = sin(φ/2)``."""
    K, E = _KE(k)
    c, s = 1 - 2 * k * k, 2 * k * math.sqrt(1 - k * k)
    L = h / ((2 * E / K - 1) * s)
    P = 16 * K * K * c / (L * L)
    return {
        "P": P,
        "phase": "line",
        "k": k,
        "phi": 2 * math.asin(k),
        "Q": P * s / c,
        "N": P * s / c,
        "edge_force": P * s / c,
        "free_length": L,
        "flat_length": 1 - 2 * L,
        "end_shortening": 2 * L * (1 - (2 * E / K - 1) * c),
        "end_moment": 0.0,
        "contact_moment": 0.0,
        "wall_gap": 0.0,
        "P_L2": P * L * L,
    }


def _line_k(P: float, h: float) -> float:
    k_lc = line_contact_start(h)["k"]
    # P(k) has a fold far beyond the lift-off (P ≈ 1100 at h = 0.1): the first root
    return _first_root(lambda k: line_at_k(k, h)["P"] - P, k_lc * (1 - 1e-12), 0.4)


def line(P: float, h: float = H_DEFAULT) -> dict[str, float]:
    """Line contact: a flat part of length ``l`` on the wall, ``P ≥ P_LC``."""
    if P < line_contact_start(h)["P"] * (1 - 1e-13):
        raise ValueError(f"line contact needs P >= P_LC, got P={P}")
    return line_at_k(_line_k(P, h), h)


def lift_off(h: float = H_DEFAULT) -> dict[str, float]:
    """Where the flat part, a clamped–clamped column of length ``l`` under ``P``, buckles
    away from the wall: ``√P l = 2π`` on the line-contact branch."""
    k_lc = line_contact_start(h)["k"]

    def f(k):
        r = line_at_k(k, h)
        return math.sqrt(r["P"]) * r["flat_length"] - TWO_PI

    return line_at_k(_first_root(f, k_lc * (1 + 1e-9), 0.4), h) | {"phase": "lift_off"}


def lifted(k_m: float, h: float = H_DEFAULT) -> dict[str, float]:
    """The branch born at the lift-off: two point contacts at ``s = a, 1 − a`` and between them
    a clamped–clamped arch hanging below the wall (``√P (1 − 2a) = 4K(k_m)``, no lateral force,
    moment ``−2 k_m √P`` at the contacts); each outer piece is a point-contact arc
    (:func:`_arc`) with that contact moment. ``k_m → 0`` is the lift-off point."""
    fl = lift_off(h)

    def eqs(u, km):
        k, beta, a = u
        arc = _arc(k, beta, a)
        return [
            arc["y"] - h,
            k * math.sqrt(arc["F"]) * math.cos(beta) - km * math.sqrt(arc["P"]),
            math.sqrt(arc["P"]) * (1 - 2 * a) - 4 * float(ellipk(km * km)),
        ]

    u = [fl["k"], math.pi / 2, fl["free_length"]]
    for t in np.linspace(0, 1, 9)[1:]:  # from the lift-off point in small steps of k_m
        u = fsolve(eqs, u, args=(t * k_m,), xtol=1e-13)
    k, beta, a = u
    arc = _arc(k, beta, a)
    if max(abs(x) for x in eqs(u, k_m)) > 1e-11:
        raise RuntimeError(f"lifted branch: no convergence at k_m={k_m}")
    return {
        "P": arc["P"],
        "phase": "lifted",
        "k_m": k_m,
        "N": arc["Q"],
        "contact_position": a,
        "end_moment": arc["m0"],
        "contact_moment": arc["mc"],
        # the arch of length l_m shortens by l_m (2 − 2E/K), as the free elastica
        "end_shortening": 1
        - 2 * arc["x"]
        - (1 - 2 * a) * (1 - (2 - 2 * float(ellipe(k_m * k_m)) / float(ellipk(k_m * k_m)))),
    }


def shoot_two_contacts(P: float, h: float = H_DEFAULT, guess=None) -> Shot:
    """Two point contacts (the lifted branch), whole rod: unknowns ``m0, Q_L, a, Q_m, l_m,
    Q_R``; residuals ``θ = 0, y = h`` at both contacts and ``θ(1) = y(1) = 0``."""

    def run(v):
        m0, QL, a, Qm, lm, QR = v
        s1 = _ivp(P, QL, [0, m0, 0, 0], a)
        s2 = _ivp(P, Qm, s1.y[:, -1], lm)
        s3 = _ivp(P, QR, s2.y[:, -1], 1 - a - lm)
        return s1, s2, s3

    def res(v):
        s1, s2, s3 = run(v)
        return [
            s1.y[0, -1],
            s1.y[3, -1] - h,
            s2.y[0, -1],
            s2.y[3, -1] - h,
            s3.y[0, -1],
            s3.y[3, -1],
        ]

    v = _solve(res, guess, "two contacts")
    m0, QL, a, Qm, lm, QR = v
    s1, s2, s3 = run(v)
    return Shot(
        P,
        [(0.0, a, QL, s1.sol), (a, a + lm, Qm, s2.sol), (a + lm, 1.0, QR, s3.sol)],
        {
            "end_moment": m0,
            "N": QL - Qm,
            "N_right": Qm - QR,
            "Q_middle": Qm,
            "contact_position": a,
            "contact_moment": s1.y[1, -1],
            "end_shortening": 1 - s3.y[2, -1],
            "sag": h - float(np.min(s2.sol(np.linspace(0, lm, 201))[3])),
        },
    )


def solution(P: float, h: float = H_DEFAULT) -> dict[str, float]:
    """The solution on the first symmetric branch at load ``P`` (phase chosen by ``P``)."""
    if P < touch(h)["P"]:
        return free(P, h)
    if P <= line_contact_start(h)["P"]:
        return point(P, h)
    return line(P, h)


def hamiltonian(theta, m, P: float, Q: float):
    """``H = m²/2 − P cos θ − Q sin θ``, constant along a free piece."""
    return 0.5 * np.asarray(m) ** 2 - P * np.cos(theta) - Q * np.sin(theta)


# ------------------------------------------------------------------------------------------
# shooting (whole rod, no symmetry assumed)
def _rhs(P: float, Q: float):
    return lambda s, z: [
        z[1],
        -P * math.sin(z[0]) + Q * math.cos(z[0]),
        math.cos(z[0]),
        math.sin(z[0]),
    ]


def _ivp(P: float, Q: float, z0, length: float):
    return solve_ivp(
        _rhs(P, Q), (0.0, length), z0, method="DOP853", rtol=RTOL, atol=ATOL, dense_output=True
    )


class Shot:
    """A shooting solution: pieces ``(s0, s1, Q, dense)`` and the unknowns found.

    ``state(s)`` gives ``(θ, m, x, y)`` at arc length ``s`` (the flat part included).
    """

    def __init__(self, P: float, pieces: list, values: dict[str, float]):
        self.P, self.pieces, self.values = P, pieces, values

    def state(self, s) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, float))
        out = np.zeros((len(s), 4))
        for i, si in enumerate(s):
            for s0, s1, _, sol in self.pieces:
                if s0 - 1e-15 <= si <= s1 + 1e-15:
                    out[i] = sol(si - s0)
                    break
            else:
                raise ValueError(f"s={si} outside the rod")
        return out

    def hamiltonian_spread(self, n: int = 201) -> float:
        """Largest variation of H along any free piece (≈ the integration error)."""
        worst = 0.0
        for s0, s1, Q, sol in self.pieces:
            if Q is None:
                continue
            z = sol(np.linspace(0, s1 - s0, n))
            H = hamiltonian(z[0], z[1], self.P, Q)
            worst = max(worst, float(np.ptp(H)))
        return worst


def _flat(x0: float, h: float):
    return lambda s: np.array(
        [0 * np.asarray(s), 0 * np.asarray(s), x0 + np.asarray(s), h + 0 * np.asarray(s)]
    )


def _solve(res, guess, name: str):
    z, info, ier, msg = fsolve(res, guess, full_output=True, xtol=1e-14)
    r = np.max(np.abs(res(z)))
    if r > 1e-10:
        raise RuntimeError(f"{name} shooting did not converge (residual {r:.2e}: {msg})")
    return z


def shoot_free(P: float, h: float = H_DEFAULT) -> Shot:
    """Unknowns ``m0, Q``; residuals ``θ(1), y(1)``."""
    k = 2 * math.sqrt(max(math.sqrt(P) / TWO_PI - 1, 1e-8))  # √P = 4K ≈ 2π (1 + k²/4)
    guess = [2 * k * math.sqrt(P), 0.0]

    def res(u):
        sol = _ivp(P, u[1], [0, u[0], 0, 0], 1.0)
        return [sol.y[0, -1], sol.y[3, -1]]

    m0, Q = _solve(res, guess, "free")
    sol = _ivp(P, Q, [0, m0, 0, 0], 1.0).sol
    z1 = sol(1.0)
    return Shot(
        P,
        [(0.0, 1.0, Q, sol)],
        {
            "end_moment": m0,
            "Q": Q,
            "end_shortening": 1 - z1[2],
            "N": 0.0,
            "wall_gap": h - sol(0.5)[3],
            "contact_moment": sol(0.5)[1],
            "flat_length": 0.0,
        },
    )


def _linear_point_guess(P: float, h: float) -> list[float]:
    w = math.sqrt(P)
    u = w / 2
    t = math.tan(u / 2)
    Q = P * h * w / (u - 2 * t)  # linear theory: Q/P = h ω / (u − 2t), u = ω/2, t = tan(u/2)
    return [-(Q / P) * t * w, Q, 2 * Q, 0.5]


def shoot_point(P: float, h: float = H_DEFAULT, guess=None) -> Shot:
    """Unknowns ``m0, Q, N, s_c``; residuals ``θ(s_c), y(s_c) − h, θ(1), y(1)``; the rod is
    integrated from the clamp to the contact with ``Q`` and on with ``Q − N``."""

    def run(u):
        m0, Q, N, sc = u
        a = _ivp(P, Q, [0, m0, 0, 0], sc)
        b = _ivp(P, Q - N, a.y[:, -1], 1 - sc)
        return a, b

    def res(u):
        a, b = run(u)
        return [a.y[0, -1], a.y[3, -1] - h, b.y[0, -1], b.y[3, -1]]

    u = _solve(res, _linear_point_guess(P, h) if guess is None else guess, "point")
    m0, Q, N, sc = u
    a, b = run(u)
    return Shot(
        P,
        [(0.0, sc, Q, a.sol), (sc, 1.0, Q - N, b.sol)],
        {
            "end_moment": m0,
            "Q": Q,
            "N": N,
            "contact_position": sc,
            "end_shortening": 1 - b.y[2, -1],
            "contact_moment": a.y[1, -1],
            "wall_gap": 0.0,
            "flat_length": 0.0,
        },
    )


def shoot_line(P: float, h: float = H_DEFAULT, guess=None) -> Shot:
    """Unknowns ``Q_L, a, l, Q_R`` (left piece on ``[0, a]``, flat part of length ``l``, right
    piece); both free pieces start at rest (``θ = m = 0``: the left one at the clamp, the right
    one at the flat part's end, ``y = h``); residuals ``m(a), y(a) − h, m(1), y(1)``.

    The clamp conditions ``θ(a) = 0`` (edge) and ``θ(1) = 0`` are *not* imposed: with ``m = 0``
    at both ends of a piece they hold to first order for every perturbation (the first integral
    ``H``), which makes the Jacobian of the straightforward formulation singular. They follow
    from ``H`` and are returned (``edge_angle``, ``clamp_angle``) as a check; so is ``m(0)``,
    zero by construction here (the closed form derives it).
    """
    if guess is None:  # linear theory: √P L = 2π, Q L / P = h
        L = TWO_PI / math.sqrt(P)
        guess = [P * h / L, L, 1 - 2 * L, -P * h / L]

    def run(u):
        QL, a, l, QR = u
        left = _ivp(P, QL, [0, 0, 0, 0], a)
        right = _ivp(P, QR, [0, 0, left.y[2, -1] + l, h], 1 - a - l)
        return left, right

    def res(u):
        left, right = run(u)
        return [left.y[1, -1], left.y[3, -1] - h, right.y[1, -1], right.y[3, -1]]

    u = _solve(res, guess, "line")
    QL, a, l, QR = u
    left, right = run(u)
    xa = left.y[2, -1]
    return Shot(
        P,
        [(0.0, a, QL, left.sol), (a, a + l, None, _flat(xa, h)), (a + l, 1.0, QR, right.sol)],
        {
            "end_moment": 0.0,
            "Q": QL,
            "N": QL,
            "edge_force": QL,
            "edge_force_right": -QR,
            "free_length": a,
            "free_length_right": 1 - a - l,
            "flat_length": l,
            "end_shortening": 1 - right.y[2, -1],
            "contact_moment": left.y[1, -1],
            "edge_angle": left.y[0, -1],
            "clamp_angle": right.y[0, -1],
            "wall_gap": 0.0,
        },
    )


def shoot_line_contact_start(h: float = H_DEFAULT) -> Shot:
    """LC by shooting: unknowns ``P, Q``; the half rod starts at rest at the clamp and must
    reach ``m = 0, y = h`` at ``s = 1/2``; the right half is integrated on with ``−Q``
    (``N = 2Q``) and must reach ``θ(1) = y(1) = 0``, checked, not imposed."""

    def res(u):
        a = _ivp(u[0], u[1], [0, 0, 0, 0], 0.5)
        return [a.y[1, -1], a.y[3, -1] - h]

    P, Q = _solve(res, [16 * math.pi**2, 16 * math.pi**2 * 2 * h], "LC")
    a = _ivp(P, Q, [0, 0, 0, 0], 0.5)
    b = _ivp(P, -Q, a.y[:, -1], 0.5)
    return Shot(
        P,
        [(0.0, 0.5, Q, a.sol), (0.5, 1.0, -Q, b.sol)],
        {
            "P": P,
            "Q": Q,
            "N": 2 * Q,
            "end_shortening": 1 - b.y[2, -1],
            "end_moment": 0.0,
            "contact_angle": a.y[0, -1],
            "clamp_angle": b.y[0, -1],
            "clamp_height": b.y[3, -1],
        },
    )


def shoot_touch(h: float = H_DEFAULT) -> Shot:
    """CE by shooting the whole rod: unknowns ``P, m0, Q``; residuals ``θ(1), y(1)`` and
    ``max y − h``, the maximum located as the interior zero of ``θ`` (an integration event)."""

    def top(s, z):
        return z[0]

    top.direction = -1

    def run(u):
        return solve_ivp(
            _rhs(u[0], u[2]),
            (0.0, 1.0),
            [0, u[1], 0, 0],
            method="DOP853",
            rtol=RTOL,
            atol=ATOL,
            dense_output=True,
            events=top,
        )

    def res(u):
        sol = run(u)
        ymax = max(sol.y_events[0][:, 3]) if len(sol.t_events[0]) else sol.y[3].max()
        return [sol.y[0, -1], sol.y[3, -1], ymax - h]

    k = math.pi * h / 2  # k/K = h with K ≈ π/2
    P, m0, Q = _solve(res, [4 * math.pi**2 * (1 + k * k / 2), 4 * math.pi * k, 0.0], "touch")
    sol = run([P, m0, Q])
    return Shot(
        P,
        [(0.0, 1.0, Q, sol.sol)],
        {
            "P": P,
            "end_moment": m0,
            "Q": Q,
            "end_shortening": 1 - sol.y[2, -1],
            "top_position": float(sol.t_events[0][0]),
        },
    )


def shoot(phase: str, P: float, h: float = H_DEFAULT) -> Shot:
    """Shooting solution of ``phase`` in {"free", "point", "line"} at load ``P``."""
    fn = {"free": shoot_free, "point": shoot_point, "line": shoot_line}
    if phase not in fn:
        raise ValueError(f"phase must be one of {sorted(fn)}, got {phase!r}")
    return fn[phase](P, h)
