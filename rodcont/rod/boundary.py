r"""Boundary, symmetry and junction conditions of the twisted rod (see ``docs/rod.md``).

Conventions: the clamp at ``s = 0`` is at the origin with frame ``q = 1`` (tangent ``e_z``); the
magnetic-tweezer end at ``s = L`` slides freely along ``e_z`` (``x = y = 0``, ``z`` free) under the
force ``f e_z`` (the lateral reactions ``F_x, F_y`` are unknowns), and its frame is rotated by
``2 π n`` about ``e_z``. With ``|q|² = 1`` preserved by the collocation, the end frame is imposed
by three conditions that are smooth in ``n``::

    q1 = q2 = 0,   sin(π n) q0 − cos(π n) q3 = 0

(``q = ±(cos π n, 0, 0, sin π n)``; the continuation stays on the lift continuous in ``n``, so a
whole turn is an ordinary point).

Half rod (symmetric solutions, ``s ∈ [0, L/2]``): invariance under the π rotation about the
horizontal axis ``a = (cos π n, sin π n, 0)`` through ``C = (0, 0, Z/2)`` with ``s ↦ L − s``
(derivation in :mod:`rodcont.rod.symmetry` and ``docs/rod.md``) gives at ``s = L/2``::

    (R − C)·b = R·b = 0          (b = e_z × a: the midpoint is on the axis)
    M·a = 0,  F·a = 0
    q0 sin(π n/2) − q3 cos(π n/2) = 0,  q1 sin(π n/2) − q2 cos(π n/2) = 0    (d1 = a)

and ``R_z(L/2) = Z/2`` defines ``Z``. The half rod does not collocate R (it feeds no equation):
with ``R(0) = 0`` built into ``R = ∫ d3``, the first condition is the integral constraint
``∫_0^{L/2} d3·b ds = 0`` (:func:`on_symmetry_axis`; the collocation's Gauss rule evaluates it
exactly as collocating R would). The clamp ``q = 1`` (four), the other four midpoint conditions
and the integral determine the seven states (:data:`~rodcont.rod.model.HALF_STATES`) and the
two lateral force components. The full rod likewise: the clamp ``q = 1`` (four), the tweezer
frame (three) and the end on the z axis as the integrals ``∫_0^L d3·e_x = ∫_0^L d3·e_y = 0``
(:func:`end_on_axis`) for seven states and two lateral forces.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca

from .model import STATES, dot, tangent

Expr = Any


def _state(v, name: str, seg: str | None):
    return v[seg, name] if seg is not None else v[name]


def _vec(v, names, seg):
    return [_state(v, n, seg) for n in names]


def axis(turns: Expr) -> tuple[list, list]:
    """Symmetry axis ``a = (cos π n, sin π n, 0)`` and ``b = e_z × a`` (symbolic)."""
    c, s = ca.cos(ca.pi * turns), ca.sin(ca.pi * turns)
    return [c, s, 0], [-s, c, 0]


def clamp_origin(a, seg: str | None = None) -> list:
    """Clamp at ``s = 0``: ``q = (1, 0, 0, 0)`` (four conditions; the origin R(0) = 0 is built
    into R = ∫ d3)."""
    q = _vec(a, ("q0", "q1", "q2", "q3"), seg)
    return [q[0] - 1, q[1], q[2], q[3]]


def on_symmetry_axis(s, x, p) -> Expr:
    """Integrand ``d3·b`` of the half rod's ``R(L/2)·b = 0`` over ``[0, L/2]`` (the midpoint on
    the symmetry axis), ``b = e_z × a``."""
    _, bv = axis(p["turns"])
    return dot(tangent(x), bv)


def tweezer_end(b, p: Mapping[str, Expr], seg: str | None = None) -> list:
    """Magnetic-tweezer frame at ``s = L``, rotated by ``2 π n`` about ``e_z`` (three; the end
    on the z axis is :func:`end_on_axis`)."""
    n = p["turns"]
    q = _vec(b, ("q0", "q1", "q2", "q3"), seg)
    return [q[1], q[2], ca.sin(ca.pi * n) * q[0] - ca.cos(ca.pi * n) * q[3]]


def end_on_axis() -> list[tuple[str, Any]]:
    """``R(L)·e_x = R(L)·e_y = 0`` (the tweezer end slides along ``e_z``) as the integrands
    ``(name, fn(s, x, p))`` of two integral constraints over the whole rod."""
    return [("end_x", lambda s, x, p: tangent(x)[0]), ("end_y", lambda s, x, p: tangent(x)[1])]


def midpoint_symmetry(b, p: Mapping[str, Expr], force, seg: str | None = None) -> list:
    """The four π-rotation symmetry conditions at ``s = L/2`` on the frame, the moment and
    the force (the fifth, on R, is the integral :func:`on_symmetry_axis`).

    Parameters
    ----------
    b
        End values at ``σ = 1`` of the half rod (:data:`~rodcont.rod.model.HALF_STATES`).
    p
        Parameter symbols (``turns`` is used).
    force
        ``(Fx, Fy, Fz)`` of the half rod.
    seg
        Segment name when the problem has several segments.
    """
    n = p["turns"]
    av, _ = axis(n)
    M = _vec(b, ("Mx", "My", "Mz"), seg)
    q0, q1, q2, q3 = _vec(b, ("q0", "q1", "q2", "q3"), seg)
    c2, s2 = ca.cos(0.5 * ca.pi * n), ca.sin(0.5 * ca.pi * n)
    return [dot(M, av), dot(list(force), av), q0 * s2 - q3 * c2, q1 * s2 - q2 * c2]


def junction(b, a, left: str, right: str) -> list:
    """Continuity of all states from the end of segment ``left`` to the start of ``right``."""
    return [a[right, n] - b[left, n] for n in STATES]


def phase_condition() -> tuple[str, Any, list[str]]:
    """``R(L/2)·b = 0`` as an integral constraint ``(name, integrand, segments)`` over the first
    half: it fixes the rotation about ``e_z`` of the isotropic full rod.

    Transverse to the circle of rotated solutions wherever the midpoint is off the axis, and it
    selects the member whose symmetry axis is ``a`` (the one the half rod computes).
    """
    return "phase", on_symmetry_axis, ["left"]
