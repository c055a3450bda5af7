"""Clamped–clamped planar elastica below a rigid frictionless flat wall ``y = h``: one BVP per
contact structure, in rodcont's BVP language (physics and references: ``docs/elastica_wall.md``,
:mod:`rodcont.problems.elastica_wall_reference`).

Structures (``build(structure, h)``), states ``(θ, m, x, y)`` on every segment:

``"free"``
    today's elastica (segment ``rod``, free ``Q``) plus the monitor ``wall_gap = h − max y``
    (its zero is the touch, ``CE``).
``"point"``
    segments ``left`` (length ``sc``) and ``right`` (length ``1 − sc``) joined at the contact,
    where ``y = h`` and ``θ = 0`` (tangency, imposed in the regular form below; it fixes the
    unknown contact position ``sc``);
    ``θ, m, x, y`` continuous; the lateral force is ``Q`` on the left and ``Q − N`` on the right
    (free ``Q, N, sc``). Monitors: ``contact_moment`` (its zero is ``LC``), ``N`` is a
    parameter (its zero would be a lift-off, ``CX``).

    Well-posedness: along a free piece ``H = m²/2 − P cos θ − Q sin θ`` is constant, so a
    piece with ``θ = 0`` at both ends has ``m_end² = m_start²``: two families of solutions,
    ``m_end = −m_start`` (the point contact) and ``m_end = +m_start``, cross where both
    vanish, i.e. at ``LC``, and there ``θ = 0`` at the ends is satisfied to first order by
    every perturbation (singular Jacobian, smallest singular value ∝ |P − P_LC|: ``LC`` was
    located 1.4e-5 off). The factor alone, ``m_start + m_end = 0``, is degenerate at the touch
    instead (``Q = 0``: ``H`` is quadratic in θ). Linearised, ``H`` gives
    ``m₀ δ(m_start + m_end) = −Q δθ_end``, so the combination
    ``m_start + m_end − √P θ_end = 0`` has the gradient ``−(Q + √P m₀) γ ≠ 0`` on the whole
    branch (``Q, m₀ ≥ 0``, not both 0): it is imposed at the contact (left piece) and at the
    right clamp (right piece), regular from below the touch through ``LC`` (measured smallest
    singular value of the shooting Jacobian ≥ 1.2e-3). Its only solution near the branch is
    ``θ_end = 0`` (the other roots are O(1) away); the angles are reported as the monitors
    ``contact_angle`` and ``clamp_angle``.
``"line"``
    segments ``left`` (length ``a``), ``flat`` (length ``l``) and ``right`` (``1 − a − l``);
    lateral force ``N1`` on the left, ``0`` on the flat part, ``−N2`` on the right (free
    ``N1, N2, a, l``: the edge forces and the lengths). The flat part starts from the left
    edge's end values (continuity), so it lies on the wall exactly when the edge has
    ``θ = m = 0, y = h``.

    Well-posedness: along a free piece ``H = m²/2 − P cos θ − Q sin θ`` is constant, so a piece
    with ``θ = 0`` at both ends and ``m = 0`` at one end has ``m = 0`` at the other, and the
    condition ``θ = 0`` at the end that is at rest is satisfied to first order by every
    perturbation: imposing it makes the Jacobian singular at every point of the branch.
    The line BVP therefore imposes the moments instead (``m = 0`` at the left clamp, the left
    edge and the right clamp, ``θ(0) = 0``, continuity: the right edge inherits ``θ = m = 0``
    from the flat part; ``Q ≠ 0`` on the whole branch); ``θ = 0`` at the edge and at
    the right clamp follow from ``H`` and are reported as the monitors ``edge_angle`` and
    ``clamp_angle`` (≈ 0, a check). The monitor ``flat_buckling = 2π − √P l`` changes sign
    where the flat part, a clamped–clamped column under ``P``, buckles off the wall (``FL``).
``"two"``
    two point contacts with an arch hanging between them (the branch born at ``FL``, which
    runs to lower ``P``); see :func:`_two_contacts`. Monitors ``contact_moment``, ``sag``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import casadi as ca
import numpy as np

from ..bvp import BVP, ProblemError

STATES = ["theta", "m", "x", "y"]
STRUCTURES = ("free", "point", "line", "two")


def _rhs(P, Q, th, m):
    return [m, -P * ca.sin(th) + Q * ca.cos(th), ca.cos(th), ca.sin(th)]


def _rhs_q(name: str | None, sign: float = 1.0):
    """Planar elastica with lateral force ``sign · p[name]`` (0 without a name)."""

    def f(s, x, p):
        Q = 0.0 if name is None else sign * p[name]
        return _rhs(p["P"], Q, x["theta"], x["m"])

    return f


def _rhs_point_right(s, x, p):
    return _rhs(p["P"], p["Q"] - p["N"], x["theta"], x["m"])


def _straight(sigma, p):
    sigma = np.asarray(sigma)
    return np.column_stack([0 * sigma, 0 * sigma, sigma, 0 * sigma])


def _max_y(sol) -> float:
    """``max y`` over the rod: the largest node value, refined by Newton on ``y' = sin θ = 0``
    (``y'' = m cos θ``) so that the monitor is smooth at the touch."""
    best = -math.inf
    for si, seg in enumerate(sol.coll.bvp.segments):
        sig, X = sol.sample_segment(si)
        i = int(np.argmax(X[:, 3]))
        s, ell = float(sig[i]), sol.length(seg.name)
        for _ in range(8):
            th, m = sol.at(s, "theta", seg.name), sol.at(s, "m", seg.name)
            if abs(m) < 1e-300:
                break
            step = -math.sin(th) / (m * math.cos(th)) / ell
            s = min(max(s + step, 0.0), 1.0)
            if abs(step) < 1e-15:
                break
        best = max(best, sol.at(s, "y", seg.name), float(X[i, 3]))
    return best


def _clamp_left(a):
    return [a["left", "theta"], a["left", "x"], a["left", "y"]]


def _moment_factor(a, b, p, seg: str):
    """``m_start + m_end − √P θ_end`` of a free piece ending at a point contact or a clamp:
    the regular form of its end's tangency (the module docstring's "point")."""
    return a[seg, "m"] + b[seg, "m"] - ca.sqrt(p["P"]) * b[seg, "theta"]


def _continuity(b, a, left: str, right: str):
    return [b[left, k] - a[right, k] for k in STATES]


def build(structure: str, h: float = 0.1, P: float = 0.0) -> BVP:
    """The elastica below the wall ``y = h`` with contact structure ``structure``.

    Parameters
    ----------
    structure
        ``"free"``, ``"point"`` or ``"line"`` (see the module docstring).
    h
        Wall height (a fixed parameter ``h``).
    P
        Starting compressive load.

    Returns
    -------
    BVP
        Free parameters besides ``P``: ``Q`` (free); ``Q, N, sc`` (point); ``N1, N2, a, l``
        (line). Their starting values are 0 (``sc = 1/2, a = 1/2``): seed them with
        :func:`seed` from a reference solution or carry them over at a rebuild.
    """
    if structure not in STRUCTURES:
        raise ProblemError(f"structure must be one of {STRUCTURES}, got {structure!r}")
    prob = BVP(f"elastica_wall_{structure}", parameters={"P": P, "h": h})
    prob.metadata["structure"] = structure
    prob.metadata["wall_height"] = h
    end = "rod" if structure == "free" else "right"
    first = "rod" if structure == "free" else "left"
    if structure == "free":
        prob.add_parameter("Q", 0.0, free=True)
        prob.add_segment("rod", STATES, _rhs_q("Q"), length=1.0, guess=_straight)
        prob.add_conditions(
            "clamped", lambda a, b, p: [a["theta"], a["x"], a["y"], b["theta"], b["y"]]
        )
        prob.add_monitor("wall_gap", lambda sol: sol.params["h"] - _max_y(sol))
        prob.add_monitor("contact_moment", lambda sol: sol.at(0.5, "m"))
    elif structure == "point":
        for name, v in (("Q", 0.0), ("N", 0.0), ("sc", 0.5)):
            prob.add_parameter(name, v, free=True)
        prob.add_segment("left", STATES, _rhs_q("Q"), length=lambda p: p["sc"])
        prob.add_segment("right", STATES, _rhs_point_right, length=lambda p: 1 - p["sc"])
        prob.add_conditions("clamp_left", lambda a, b, p: _clamp_left(a))
        prob.add_conditions(
            "contact",
            lambda a, b, p: (
                [
                    b["left", "y"] - p["h"],
                    _moment_factor(a, b, p, "left"),
                ]
                + _continuity(b, a, "left", "right")
            ),
        )
        prob.add_conditions(
            "clamp_right",
            lambda a, b, p: [
                b["right", "y"],
                _moment_factor(a, b, p, "right"),
            ],
        )
        prob.add_monitor("contact_moment", lambda sol: sol.end("m", "left"))
        prob.add_monitor("contact_angle", lambda sol: sol.end("theta", "left"))
        prob.add_monitor("clamp_angle", lambda sol: sol.end("theta", "right"))
    elif structure == "line":
        for name, v in (("N1", 0.0), ("N2", 0.0), ("a", 0.5), ("l", 0.0)):
            prob.add_parameter(name, v, free=True)
        prob.add_segment("left", STATES, _rhs_q("N1"), length=lambda p: p["a"])
        prob.add_segment("flat", STATES, _rhs_q(None), length=lambda p: p["l"])
        prob.add_segment("right", STATES, _rhs_q("N2", -1.0), length=lambda p: 1 - p["a"] - p["l"])
        prob.add_conditions("clamp_left", lambda a, b, p: _clamp_left(a) + [a["left", "m"]])
        prob.add_conditions(
            "edge_left",
            lambda a, b, p: (
                [b["left", "m"], b["left", "y"] - p["h"]] + _continuity(b, a, "left", "flat")
            ),
        )
        prob.add_conditions("edge_right", lambda a, b, p: _continuity(b, a, "flat", "right"))
        prob.add_conditions("clamp_right", lambda a, b, p: [b["right", "m"], b["right", "y"]])
        prob.add_monitor("edge_angle", lambda sol: sol.end("theta", "left"))
        prob.add_monitor("clamp_angle", lambda sol: sol.end("theta", "right"))
        prob.add_monitor(
            "flat_buckling", lambda sol: 2 * math.pi - math.sqrt(sol.params["P"]) * sol.params["l"]
        )
        prob.add_monitor("flat_height", lambda sol: sol.end("y", "flat") - sol.params["h"])
    if structure == "two":
        _two_contacts(prob)
    prob.add_monitor("end_shortening", lambda sol: 1.0 - sol.end("x", end))
    prob.add_monitor("end_moment", lambda sol: sol.start("m", first))
    return prob


def _rhs_two(seg: str):
    def f(s, x, p):
        Q = {"left": p["Qm"] + p["NA"], "mid": p["Qm"], "right": p["Qm"] - p["NB"]}[seg]
        return _rhs(p["P"], Q, x["theta"], x["m"])

    return f


def _two_contacts(prob: BVP) -> None:
    """Two point contacts at ``s = a`` and ``s = a + lm`` with an arch ``mid`` between them
    (the branch born where the flat part lifts off). Lateral force ``Qm`` in the arch,
    ``Qm + NA`` left of it, ``Qm − NB`` right of it (free ``NA, NB, Qm, a, lm``). The outer
    pieces are point-contact arcs with the combined conditions of ``point``; the arch, whose
    lateral force vanishes at the lift-off, takes ``θ = 0`` at its far end as such (its
    moment factor ``m_B = m_A`` would be degenerate there, as the point's is at the touch).
    The line contact (a flat arch) solves this BVP too: the two branches cross at ``FL``."""
    for name, v in (("NA", 0.0), ("NB", 0.0), ("Qm", 0.0), ("a", 1 / 3), ("lm", 1 / 3)):
        prob.add_parameter(name, v, free=True)
    prob.add_segment("left", STATES, _rhs_two("left"), length=lambda p: p["a"])
    prob.add_segment("mid", STATES, _rhs_two("mid"), length=lambda p: p["lm"])
    prob.add_segment("right", STATES, _rhs_two("right"), length=lambda p: 1 - p["a"] - p["lm"])
    prob.add_conditions("clamp_left", lambda a, b, p: _clamp_left(a))
    prob.add_conditions(
        "contact_A",
        lambda a, b, p: (
            [
                b["left", "y"] - p["h"],
                _moment_factor(a, b, p, "left"),
            ]
            + _continuity(b, a, "left", "mid")
        ),
    )
    prob.add_conditions(
        "contact_B",
        lambda a, b, p: (
            [b["mid", "y"] - p["h"], b["mid", "theta"]] + _continuity(b, a, "mid", "right")
        ),
    )
    prob.add_conditions(
        "clamp_right",
        lambda a, b, p: [
            b["right", "y"],
            _moment_factor(a, b, p, "right"),
        ],
    )
    prob.add_monitor("contact_moment", lambda sol: sol.end("m", "left"))
    prob.add_monitor("contact_angle", lambda sol: sol.end("theta", "left"))
    prob.add_monitor("clamp_angle", lambda sol: sol.end("theta", "right"))
    prob.add_monitor("sag", lambda sol: sol.params["h"] - float(np.min(sol.nodes("y", "mid"))))


def seed(prob: BVP, state, params: Mapping[str, float]) -> BVP:
    """Give ``prob`` starting values: ``state(s)`` returns ``(θ, m, x, y)`` rows at arc lengths
    ``s`` (e.g. :meth:`~rodcont.problems.elastica_wall_reference.Shot.state`), ``params`` the
    parameter values (those of ``prob`` that are missing keep theirs)."""
    for k, v in params.items():
        if k in prob.parameters:
            prob.parameters[k] = float(v)
    p = prob.parameters
    starts = {"rod": (0.0, 1.0), "left": (0.0, p.get("sc", p.get("a", 0.5)))}
    if prob.metadata["structure"] == "point":
        starts["right"] = (p["sc"], 1 - p["sc"])
    elif prob.metadata["structure"] == "line":
        starts["flat"] = (p["a"], p["l"])
        starts["right"] = (p["a"] + p["l"], 1 - p["a"] - p["l"])
    elif prob.metadata["structure"] == "two":
        starts["mid"] = (p["a"], p["lm"])
        starts["right"] = (p["a"] + p["lm"], 1 - p["a"] - p["lm"])
    for seg in prob.segments:
        s0, ell = starts[seg.name]
        seg.guess = lambda sigma, q, s0=s0, ell=ell: state(s0 + ell * np.asarray(sigma))
    return prob


def _extent(structure: str, p: Mapping[str, float]) -> dict[str, tuple[float, float]]:
    """Start (arc length) and length of every segment of ``structure`` at parameters ``p``."""
    if structure == "free":
        return {"rod": (0.0, 1.0)}
    if structure == "point":
        return {"left": (0.0, p["sc"]), "right": (p["sc"], 1 - p["sc"])}
    return {
        "left": (0.0, p["a"]),
        "flat": (p["a"], p["l"]),
        "right": (p["a"] + p["l"], 1 - p["a"] - p["l"]),
    }


def state_of(sol):
    """``s ↦ (θ, m, x, y)`` rows of a computed :class:`~rodcont.solution.Solution` of any
    structure, at arc lengths ``s`` (a segment's end wins at a junction)."""
    ext = _extent(sol.coll.bvp.metadata["structure"], sol.params)
    names = [seg.name for seg in sol.coll.bvp.segments]

    def state(s):
        s = np.atleast_1d(np.asarray(s, float))
        out = np.zeros((len(s), 4))
        for name, (s0, ell) in ext.items():
            inside = (s >= s0 - 1e-15) & (s <= s0 + ell + 1e-15)
            if ell > 0 and inside.any():
                sig = np.clip((s[inside] - s0) / ell, 0.0, 1.0)
                out[inside] = sol.coll.evaluate(sol.u, sol.mesh, names.index(name), sig)
        return out

    return state


def rebuild(sol, structure: str) -> BVP:
    """The BVP of ``structure`` seeded from a solution of the previous one at the event that
    ends it: free → point at the touch (contact at the highest point, ``N = 0``), point →
    line at ``LC`` (``l = 0``, the contact force shared by the edges: ``N1 = Q``,
    ``N2 = N − Q``). A user's rebuild hook, written with :func:`seed`."""
    old, p = sol.coll.bvp.metadata["structure"], sol.params
    prob = build(structure, p["h"], p["P"])
    if (old, structure) == ("free", "point"):
        ys = sol.nodes("y")
        sig, X = sol.sample_segment(0)
        sc = float(sig[int(np.argmax(X[:, 3]))]) if ys.size else 0.5
        new = {"Q": p["Q"], "N": 0.0, "sc": sc}
    elif (old, structure) == ("point", "line"):
        new = {"N1": p["Q"], "N2": p["N"] - p["Q"], "a": p["sc"], "l": 0.0}
    elif (old, structure) == ("point", "free"):  # the contact force returned to zero
        new = {"Q": p["Q"]}
    else:
        raise ProblemError(f"no rebuild from {old!r} to {structure!r}")
    return seed(prob, state_of(sol), {"P": p["P"]} | new)


def seed_from_reference(prob: BVP, P: float) -> BVP:
    """Seed ``prob`` with the shooting solution of its structure at load ``P``."""
    from . import elastica_wall_reference as ref

    structure, h = prob.metadata["structure"], prob.parameters["h"]
    shot = ref.shoot(structure, P, h)
    v = shot.values
    names = {
        "free": {"Q": v["Q"]},
        "point": {"Q": v["Q"], "N": v["N"], "sc": v.get("contact_position", 0.5)},
        "line": {
            "N1": v.get("edge_force", 0.0),
            "N2": v.get("edge_force_right", 0.0),
            "a": v.get("free_length", 0.5),
            "l": v.get("flat_length", 0.0),
        },
    }
    return seed(prob, shot.state, {"P": P} | names[structure])


# -- the scene: one problem per structure, switched by the run at its events --------------
NEXT = {("free", "CE"): "point", ("point", "LC"): "line", ("point", "CX"): "free"}


def with_events(prob: BVP) -> BVP:
    """The structure's events and the rebuild hook that follows them (:mod:`rodcont.run`):
    the touch (``CE``: ``wall_gap`` = 0) opens the point-contact structure, the contact's
    moment reaching 0 (``LC``) the line contact, the contact force returning to 0 (``CX``)
    the free rod again; ``FL`` (the flat part buckles off the wall, subcritically: the
    line contact is unstable beyond it) ends the run."""
    structure = prob.metadata["structure"]
    if structure == "free":
        prob.add_event("wall_gap", 0.0, kind="CE", action="rebuild")
    elif structure == "point":
        prob.add_event("contact_moment", 0.0, kind="LC", action="rebuild")
        prob.add_event("N", 0.0, kind="CX", action="rebuild")
    elif structure == "line":
        prob.add_event("flat_buckling", 0.0, kind="FL", action="stop")
    prob.structure = {
        "contact": {"free": "none", "point": "point", "line": "line"}.get(structure, structure)
    }
    prob.rebuild = _rebuild_hook
    return prob


def _rebuild_hook(sol, stop):
    from ..run import Rebuilt

    old = sol.coll.bvp.metadata["structure"]
    structure = NEXT.get((old, stop.event.kind))
    if structure is None:
        return None
    return Rebuilt(with_events(rebuild(sol, structure)), seeded=True)


def scene(wall: dict | None = None, P: float = 0.0) -> BVP:
    """The clamped–clamped elastica (``problem: elastica``); with ``wall: {height: h}`` a rigid
    frictionless wall at ``y = h`` and the contact structures it leads to, switched
    automatically; without it no contact unknowns (:func:`rodcont.problems.elastica.build`)."""
    from . import elastica

    h = (wall or {}).get("height")
    if h is None:
        return elastica.build(P)
    if not h > 0:
        raise ValueError(f"wall.height must be > 0, got {h}")
    return with_events(build("free", float(h), P))
