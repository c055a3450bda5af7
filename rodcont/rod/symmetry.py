r"""The pi-rotation symmetry of the clamped twisted rod and its midpoint conditions (half rod).

Both ends clamped on the ``z`` axis (frame ``q(0) = 1``; at ``s = L`` the frame rotated by
``2 pi n`` about ``e_z``, ``q(L) = (cos pi n, 0, 0, sin pi n)`` for the quaternion field that is
continuous from ``q(0) = 1``), ``C = (0, 0, Z/2)``.  The symmetric solutions are invariant under the
pi rotation ``R_a`` about the axis ``a`` through ``C`` with ``s -> L - s``:

* ``R(L-s) - C = R_a (R(s) - C)``, ``t(L-s) = -R_a t(s)``, ``F(L-s) = -R_a F(s)``,
  ``M(L-s) = -R_a M(s)``, frame ``(d1, d2, d3)(L-s) = (R_a d1, -R_a d2, -R_a d3)(s)``, i.e.
  ``q(L-s) = -q_a q(s) i`` with ``q_a = (0, a)``, ``i = (0, 1, 0, 0)``.
* Matching the clamps, ``q(L) = -q_a i`` gives ``a = (cos pi n, sin pi n, 0)``: the clamp rotation
  ``2 pi n`` is the angle ``pi n`` of the symmetry axis, measured from the clamp's ``d1``.
* At ``s = L/2``: ``R - C`` parallel to ``a``; ``t.a = F.a = M.a = 0``; ``d1 = a`` (sign fixed
  by the lift), ``q(L/2) = q_z(pi n) q_x(beta)`` for some ``beta``, equivalently
  ``q0 sin(pi n/2) - q3 cos(pi n/2) = 0`` and ``q1 sin(pi n/2) - q2 cos(pi n/2) = 0``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "clamp_quaternion",
    "midpoint_quaternion",
    "midpoint_residuals",
    "mirror_half_rod",
    "qmul",
    "symmetry_axis",
]


def qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (scalar first), broadcasting over leading axes."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    # written out by components: np.cross costs ~20 us a call, more than the whole product;
    # every component mixes p and q, so all four have the broadcast shape
    p0, p1, p2, p3 = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    q0, q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
            p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
            p0 * q2 + p2 * q0 + p3 * q1 - p1 * q3,
            p0 * q3 + p3 * q0 + p1 * q2 - p2 * q1,
        ],
        axis=-1,
    )


def symmetry_axis(n: float) -> np.ndarray:
    """Direction ``a = (cos pi n, sin pi n, 0)`` of the pi-rotation axis for ``n`` clamp turns."""
    return np.array([np.cos(np.pi * n), np.sin(np.pi * n), 0.0])


def clamp_quaternion(n: float) -> np.ndarray:
    """End-clamp quaternion ``(cos pi n, 0, 0, sin pi n)`` (rotation ``2 pi n`` about ``e_z``)."""
    return np.array([np.cos(np.pi * n), 0.0, 0.0, np.sin(np.pi * n)])


def midpoint_quaternion(n: float, beta: float) -> np.ndarray:
    """Midpoint frame of a symmetric solution: ``q_z(pi n) q_x(beta)``.

    ``d1 = a``; ``t`` lies in the plane normal to ``a`` at angle ``beta`` from ``e_z``.
    """
    qz = np.array([np.cos(np.pi * n / 2), 0.0, 0.0, np.sin(np.pi * n / 2)])
    qx = np.array([np.cos(beta / 2), np.sin(beta / 2), 0.0, 0.0])
    return qmul(qz, qx)


def midpoint_residuals(
    n: float,
    Z: float,
    R: np.ndarray,
    q: np.ndarray | None = None,
    t: np.ndarray | None = None,
    F: np.ndarray | None = None,
    M: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Residuals of the symmetry conditions at ``s = L/2`` (all zero on a symmetric solution).

    Parameters
    ----------
    n : float
        Clamp turns.
    Z : float
        End-to-end distance (``C = (0, 0, Z/2)``).
    R : (3,) array
        Midpoint position.
    q : (4,) array, optional
        Midpoint quaternion (scalar first) of the field continuous from ``q(0) = 1``.
    t, F, M : (3,) arrays, optional
        Midpoint tangent, internal force, internal moment.

    Returns
    -------
    dict
        ``R`` (2: ``(R - C).(e_z x a)``, ``R_z - Z/2``), ``t``, ``F``, ``M`` (their ``a``
        components), ``q`` (the two independent equations), ``q_full`` (``q + q_a q i``, four
        components of rank 2), for the arguments given.
    """
    a = symmetry_axis(n)
    b = np.cross([0.0, 0.0, 1.0], a)
    d = np.asarray(R, dtype=float) - np.array([0.0, 0.0, 0.5 * Z])
    out: dict[str, np.ndarray] = {"R": np.array([d @ b, d[2]])}
    for name, v in (("t", t), ("F", F), ("M", M)):
        if v is not None:
            out[name] = np.array([np.asarray(v, dtype=float) @ a])
    if q is not None:
        q = np.asarray(q, dtype=float)
        c, s = np.cos(np.pi * n / 2), np.sin(np.pi * n / 2)
        out["q"] = np.array([q[0] * s - q[3] * c, q[1] * s - q[2] * c])
        qa = np.concatenate([[0.0], a])
        out["q_full"] = q + qmul(qmul(qa, q), np.array([0.0, 1.0, 0.0, 0.0]))
    return out


def mirror_half_rod(
    n: float, Z: float, L: float, s: np.ndarray, fields: dict[str, np.ndarray]
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Second half of a symmetric solution from the first (``s in [0, L/2]``).

    Parameters
    ----------
    n, Z, L : float
        Turns, end-to-end distance, length.
    s : (N,) array
        Arc length on the first half.
    fields : dict
        Any of ``R``, ``t``, ``F``, ``M`` (``(N, 3)``) and ``q`` (``(N, 4)``).

    Returns
    -------
    s_mirror, mirrored : tuple
        ``L - s`` and the fields there.
    """
    a = symmetry_axis(n)
    Ra = 2.0 * np.outer(a, a) - np.eye(3)
    C = np.array([0.0, 0.0, 0.5 * Z])
    out: dict[str, np.ndarray] = {}
    for key, v in fields.items():
        v = np.asarray(v, dtype=float)
        if key == "R":
            out[key] = C + (v - C) @ Ra.T
        elif key in ("t", "F", "M"):
            out[key] = -v @ Ra.T
        elif key == "q":
            out[key] = v @ _mirror_quaternion_matrix(a).T
        else:
            raise KeyError(key)
    return L - np.asarray(s, dtype=float), out


def _mirror_quaternion_matrix(a: np.ndarray) -> np.ndarray:
    """Matrix of the linear map ``q -> -q_a q i`` (``q_a = (0, a)``, ``i = (0, 1, 0, 0)``).

    Written out (``q i = (-q1, q0, q3, -q2)``, then ``-q_a`` from the left) because two
    :func:`qmul` calls cost more than mirroring a whole half rod.
    """
    a0, a1, a2 = a
    return np.array(
        [[a0, 0.0, -a2, a1], [0.0, a0, a1, a2], [-a2, a1, -a0, 0.0], [a1, a2, 0.0, -a0]]
    )
