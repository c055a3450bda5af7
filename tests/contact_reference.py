"""Independent reference for the self-contact tests: shooting over the symmetric half rod.

Written apart from rodcont: the frame is a rotation matrix (three directors integrated with
``d_i' = ω × d_i``), the centreline is integrated with the rest, and the ODE is solved by
scipy's adaptive ``solve_ivp`` (DOP853, rtol 1e-12) with the unknowns found by ``fsolve``.
Conditions at the midpoint s = L/2 (L = 1, K0 = 1), a = (cos πn, sin πn, 0), b = e_z × a:
R·b = 0, M·a = 0, F·a = 0, d1·b = d1·e_z = 0 (d1 = a). Contact at s1 with the partner distance
2|P(R − C)| = 2ρ, P(R − C)·t = 0, F jumps by −ΔF P(R − C)/|P(R − C)|; C = (0, 0, Cz) with Cz
an unknown of its own and the condition Cz = R_z(L/2).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve


def _cross(u, v):
    return [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]


def _rhs(K3: float, F: np.ndarray):
    Fl = [float(x) for x in F]

    def f(s, y):  # plain floats: numpy's per-call cost would dominate on 3-vectors
        y = y.tolist()
        d1, d2, d3, M = y[3:6], y[6:9], y[9:12], y[12:15]
        c1 = M[0] * d1[0] + M[1] * d1[1] + M[2] * d1[2]
        c2 = M[0] * d2[0] + M[1] * d2[1] + M[2] * d2[2]
        c3 = (M[0] * d3[0] + M[1] * d3[1] + M[2] * d3[2]) / K3
        om = [c1 * d1[k] + c2 * d2[k] + c3 * d3[k] for k in range(3)]
        return d3 + _cross(om, d1) + _cross(om, d2) + _cross(om, d3) + _cross(Fl, d3)

    return f


def integrate(y0: np.ndarray, s0: float, s1: float, K3: float, F: np.ndarray) -> np.ndarray:
    """The state ``[R, d1, d2, d3, M]`` at ``s1`` from ``y0`` at ``s0``."""
    if s1 == s0:
        return np.array(y0, float)
    r = solve_ivp(_rhs(K3, F), (s0, s1), y0, method="DOP853", rtol=1e-12, atol=1e-13)
    return r.y[:, -1]


def start(M0: np.ndarray) -> np.ndarray:
    return np.concatenate([np.zeros(3), np.eye(3).ravel(), M0])


def midpoint(y: np.ndarray, F: np.ndarray, n: float) -> list[float]:
    a = np.array([np.cos(np.pi * n), np.sin(np.pi * n), 0.0])
    b = np.array([-a[1], a[0], 0.0])
    R, d1, M = y[0:3], y[3:6], y[12:15]
    return [R @ b, M @ a, F @ a, d1 @ b, d1[2]]


def perp(R: np.ndarray, cz: float, n: float) -> np.ndarray:
    a = np.array([np.cos(np.pi * n), np.sin(np.pi * n), 0.0])
    d = R - np.array([0.0, 0.0, cz])
    return d - (d @ a) * a


def one_contact(
    x: np.ndarray, n: float | None, f: float, K3: float, rho: float, dF_zero: bool = False
):
    """Residual and pieces of the one-contact half rod.

    ``x = [M0 (3), Fx, Fy, s1, dF or n, Cz]``: with ``dF_zero`` (the contact onset) the fifth
    unknown is ``n`` and ΔF = 0, else it is ΔF at the given ``n``.
    """
    M0, Fx, Fy, s1, v, cz = x[:3], x[3], x[4], x[5], x[6], x[7]
    if dF_zero:
        n, dF = v, 0.0
    else:
        dF = v
    F0 = np.array([Fx, Fy, f])
    y1 = integrate(start(M0), 0.0, s1, K3, F0)
    w = perp(y1[0:3], cz, n)
    F1 = F0 - dF * w / np.linalg.norm(w)
    y2 = integrate(y1, s1, 0.5, K3, F1)
    res = midpoint(y2, F1, n) + [w @ w - rho * rho, w @ y1[9:12], cz - y2[2]]
    return np.array(res), dict(n=n, dF=dF, F0=F0, F1=F1, y1=y1, y2=y2, s1=s1)


def solve_one_contact(
    guess: np.ndarray, n: float | None, f: float, K3: float, rho: float, dF_zero: bool = False
) -> dict:
    """Solve :func:`one_contact` from ``guess``; returns n, z, torque, ΔF, s1, F0, F1, H."""
    x, info, ier, msg = fsolve(
        lambda x: one_contact(x, n, f, K3, rho, dF_zero)[0], guess, xtol=1e-13, full_output=True
    )
    res, d = one_contact(x, n, f, K3, rho, dF_zero)
    if ier != 1 and np.max(np.abs(res)) > 1e-9:
        raise RuntimeError(f"shooting did not converge: {msg} (residual {res})")
    y1, y2 = d["y1"], d["y2"]
    t1, M1, d1, d2 = y1[9:12], y1[12:15], y1[3:6], y1[6:9]
    m = np.array([M1 @ d1, M1 @ d2, M1 @ t1])
    e = 0.5 * (m[0] ** 2 + m[1] ** 2 + m[2] ** 2 / K3)
    return dict(
        n=d["n"],
        z=2 * y2[2],
        torque=float(x[2]),
        dF=d["dF"],
        s1=x[5],
        residual=float(np.max(np.abs(res))),
        x=x,
        H_left=e + d["F0"] @ t1,
        H_right=e + d["F1"] @ t1,
    )


def k_contacts(x: np.ndarray, n: float, f: float, K3: float, rho: float, k: int):
    """Residual of the half rod with ``k`` contacts, ``x = [M0 (3), Fx, Fy, s_1..s_k,
    ΔF_1..ΔF_k, Cz]``; also the forces on the pieces and the states at the contacts."""
    M0, Fx, Fy = x[:3], x[3], x[4]
    s, dF, cz = x[5 : 5 + k], x[5 + k : 5 + 2 * k], x[5 + 2 * k]
    F = np.array([Fx, Fy, f])
    y, s_prev, res, forces, at = start(M0), 0.0, [], [F], []
    for i in range(k):
        y = integrate(y, s_prev, s[i], K3, F)
        w = perp(y[0:3], cz, n)
        res += [w @ w - rho * rho, w @ y[9:12]]
        F = F - dF[i] * w / np.linalg.norm(w)
        forces.append(F)
        at.append(y)
        s_prev = s[i]
    y = integrate(y, s_prev, 0.5, K3, F)
    return np.array(midpoint(y, F, n) + res + [cz - y[2]]), forces, at, y


def solve_k_contacts(guess: np.ndarray, n: float, f: float, K3: float, rho: float, k: int) -> dict:
    """Solve :func:`k_contacts` from ``guess``: z, torque, s, ΔF, H on both sides of each
    contact."""
    x = fsolve(lambda x: k_contacts(x, n, f, K3, rho, k)[0], guess, xtol=1e-13)
    res, forces, at, y = k_contacts(x, n, f, K3, rho, k)
    if np.max(np.abs(res)) > 1e-9:
        raise RuntimeError(f"shooting did not converge (residual {res})")
    H = []
    for i, yi in enumerate(at):
        d1, d2, t, M = yi[3:6], yi[6:9], yi[9:12], yi[12:15]
        e = 0.5 * ((M @ d1) ** 2 + (M @ d2) ** 2 + (M @ t) ** 2 / K3)
        H.append((e + forces[i] @ t, e + forces[i + 1] @ t))
    return dict(
        z=2 * y[2],
        torque=float(x[2]),
        s=x[5 : 5 + k],
        dF=x[5 + k : 5 + 2 * k],
        H=H,
        residual=float(np.max(np.abs(res))),
    )
