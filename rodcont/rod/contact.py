r"""Self-contact of the symmetric half rod: point contacts with force jumps, switched by events.

In a symmetric solution (:mod:`rodcont.rod.symmetry`) the points ``s`` and ``L − s`` are mirror
partners: ``R(L − s) − C = Q_a (R(s) − C)``, so their distance is ``2 |P (R(s) − C)|`` with
``P = I − a aᵀ`` (twice the distance of ``R(s)`` from the symmetry axis). The rod of radius ρ
touches itself where that distance is ``2ρ``.

Structures (``k`` = number of contact points on the half rod ``[0, L/2]``):

* ``k = 0``: the half-rod problem of :func:`rodcont.rod.scenes.twisted_rod` unchanged (one
  segment ``rod``, R not collocated), plus the monitors ``contacts`` and ``contact_gap``
  (smallest interior local minimum of the partner distance minus 2ρ), the event ``CE`` on
  ``contact_gap = 0`` and the rebuild hook.
* ``k ≥ 1`` (:func:`contact_problem`): segments ``part0 … partk`` split at the contact points
  ``s_1 < … < s_k`` (free parameters ``contact_s{i}``; segment lengths ``s_1``,
  ``s_{i+1} − s_i``, ``L/2 − s_k``). States :data:`CONTACT_STATES`: R is collocated here
  (``R' = d3``), because the contact conditions need ``R(s_i)`` and ``C = (0, 0, R_z(L/2))``
  as end values of segments. The force is constant on each segment: ``(force_x, force_y,
  tension)`` on ``part0``, free parameters ``force{i}_x, _y, _z`` on ``part{i}``. At contact
  ``i`` (the end of ``part{i-1}``), with ``d = R − C``:

  - q, M, R continuous (10);
  - ``|P d|² = ρ²`` (partner distance 2ρ) and ``P d · t = 0`` (tangency: the distance is
    stationary), 2;
  - ``F_{i−1} − F_i = ΔF_i P d / ρ`` (the jump ``F(s_i⁻) = F(s_i⁺) + ΔF_i n̂_i``, ``n̂_i`` the
    unit vector from the partner, ``= P d / ρ`` where the distance holds), 3, with
    ``ΔF_i`` = ``contact_dF{i}`` free.

  Clamp ``q = 1``, ``R = 0`` (7) and at ``L/2`` ``R·b = 0``, ``M·a = 0``, ``F_k·a = 0`` and
  the two frame conditions (5): ``12 + 15 k`` conditions for ``10 (k + 1)`` states and
  ``2 + 5 k`` free parameters. The moment is continuous; ``H = ½ m·K⁻¹m + F·t`` is
  continuous across a contact because ``n̂·t = 0`` there (tangency).

Events of a ``k``-contact structure: ``CE`` (``contact_gap`` reaches 0: one contact more),
``CX`` (a ``contact_dF{i}`` reaches 0: that contact leaves), ``CS`` (``contact_curv{i}``,
half the second derivative of ``|P d|²`` at contact ``i``, reaches 0: the contact turns
degenerate: :func:`split` into two, refused where a line contact opens). Each event
rebuilds the problem with the new structure (:class:`rodcont.run.Rebuilt`) from the located
point (CS: from a first point of the new structure that the hook solves for), started on the
admissible side by :class:`ContactRun`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..bvp import BVP
from ..run import Rebuilt, Run
from ..solution import Solution
from . import boundary
from .model import STATES, directors, dot, rod_rhs, tangent
from .symmetry import symmetry_axis

log = logging.getLogger(__name__)

R_STATES: tuple[str, ...] = ("Rx", "Ry", "Rz")
CONTACT_STATES: tuple[str, ...] = STATES + R_STATES
"""States of the contact structures: frame, moment and the collocated centreline."""

GAP_SAMPLES = 400
"""Samples of the partner distance over the half rod (per structure, spread over segments by
length) before the interior minima are refined by Newton."""


@dataclass
class ContactModel:
    """What every structure of one contact scene shares.

    Attributes
    ----------
    radius
        ρ/L (the cross-section radius, scaled).
    stiffness
        ``p -> (K1, K2, K3)``.
    finish
        ``finish(problem, layout)``: registers the rod monitors and the units of the scene on a
        new problem (the scene's own, so that every structure reports the same columns).
    base
        ``base(params)``: the scene's contact-free half rod (with :func:`attach` done).
    layout_for
        ``layout_for(problem)``: the :class:`~rodcont.rod.monitors.Layout` of a structure.
    """

    radius: float
    stiffness: Callable
    finish: Callable[[BVP, object], None]
    base: Callable[[dict], BVP]
    layout_for: Callable[[BVP], object]


def segment_names(k: int) -> list[str]:
    """Segment names of the ``k``-contact structure."""
    return [f"part{i}" for i in range(k + 1)]


def force_names(i: int) -> tuple[str, str, str]:
    """Parameter names of the force on segment ``i`` (``part0``: the scene's)."""
    return (
        ("force_x", "force_y", "tension")
        if i == 0
        else (f"force{i}_x", f"force{i}_y", f"force{i}_z")
    )


def segment_force(p, i: int) -> tuple:
    """Force ``(Fx, Fy, Fz)`` on segment ``i`` of a contact structure (symbols or numbers)."""
    return tuple(p[n] for n in force_names(i))


def n_contacts(prob: BVP) -> int:
    """Number of contact points of a problem's structure (0 for the contact-free half rod)."""
    return int(prob.structure.get("contacts", 0))


# ------------------------------------------------------------------------------------------
# the k-contact problem
def contact_problem(model: ContactModel, k: int, params: dict[str, float]) -> BVP:
    """The half rod with ``k ≥ 1`` contact points (see the module docstring).

    Parameters
    ----------
    model
        The scene's :class:`ContactModel`.
    k
        Number of contacts.
    params
        Values of the scene's parameters (``turns``, ``tension``, ``K3``, …): the new
        problem's unknowns are set by the rebuild.
    """
    if k < 1:
        raise ValueError("contact_problem needs k >= 1 (k = 0 is the scene's half rod)")
    rho = float(model.radius)
    par = {n: float(params[n]) for n in ("turns", "tension", "K3")}
    par.update({"force_x": 0.0, "force_y": 0.0})
    free = ["force_x", "force_y"]
    for i in range(1, k + 1):
        for n in (f"contact_s{i}", f"contact_dF{i}", *force_names(i)):
            par[n] = 0.0
            free.append(n)
    prob = BVP(f"twisted_rod_half_contact{k}", parameters=par, free=free, structure={"contacts": k})
    names = segment_names(k)

    def length(i):
        if i == 0:
            return lambda p: p["contact_s1"]
        if i == k:
            return lambda p, i=i: 0.5 - p[f"contact_s{i}"]
        return lambda p, i=i: p[f"contact_s{i + 1}"] - p[f"contact_s{i}"]

    for i, nm in enumerate(names):
        base = rod_rhs(model.stiffness, lambda p, i=i: segment_force(p, i))

        def rhs(s, x, p, base=base):
            return [*base(s, x, p), *tangent(x)]

        prob.add_segment(nm, CONTACT_STATES, rhs, length=length(i))
    first, last = names[0], names[-1]
    prob.add_conditions(
        "clamp", lambda a, b, p: boundary.clamp_origin(a, first) + [a[first, r] for r in R_STATES]
    )
    for i in range(1, k + 1):
        left, right = names[i - 1], names[i]
        prob.glue(left, right, CONTACT_STATES, name=f"junction{i}")
        prob.add_conditions(
            f"contact{i}",
            lambda a, b, p, i=i, left=left: _contact_conditions(
                b.segment(left), b[last, "Rz"], p, i, rho
            ),
        )
    prob.add_conditions(
        "symmetry",
        lambda a, b, p: (
            boundary.midpoint_symmetry(b, p, segment_force(p, k), last)
            + [dot([b[last, r] for r in R_STATES], boundary.axis(p["turns"])[1])]
        ),
    )
    return prob


def _contact_conditions(x, cz, p, i: int, rho: float) -> list:
    """Distance 2ρ, tangency and the force jump at the end ``x`` of the segment before contact
    ``i`` (``cz``: the midpoint height Z/2)."""
    av, _ = boundary.axis(p["turns"])
    d = [x["Rx"], x["Ry"], x["Rz"] - cz]
    da = dot(d, av)
    w = [d[j] - da * av[j] for j in range(3)]  # P d
    t = directors(x["q0"], x["q1"], x["q2"], x["q3"])[2]
    Fl, Fr = segment_force(p, i - 1), segment_force(p, i)
    dF = p[f"contact_dF{i}"]
    return [dot(w, w) - rho * rho, dot(w, t)] + [Fl[j] - Fr[j] - dF * w[j] / rho for j in range(3)]


# ------------------------------------------------------------------------------------------
# numeric side: the half rod of any structure as global fields of s
@dataclass
class HalfFields:
    """The computed half rod of one solution as piecewise polynomials of ``s ∈ [0, L/2]``.

    Attributes
    ----------
    breaks
        Segment boundaries ``[0, s_1, …, s_k, 1/2]``.
    R, q, M
        ``scipy.interpolate.PPoly`` of the fields (pieces: the mesh intervals).
    forces
        ``(k + 1, 3)``: the force on each segment.
    turns
        ``n``.
    """

    breaks: np.ndarray
    R: object
    q: object
    M: object
    forces: np.ndarray
    turns: float

    @property
    def cz(self) -> float:
        """``Z/2`` (the midpoint height)."""
        return float(self.R(self.breaks[-1])[2])

    def states(self, s: np.ndarray, names: Sequence[str]) -> np.ndarray:
        """States by name at ``s``: ``(len(s), len(names))``."""
        s = np.asarray(s, float)
        cols = {"R": self.R(s), "q": self.q(s), "M": self.M(s)}
        idx = {
            "q0": ("q", 0),
            "q1": ("q", 1),
            "q2": ("q", 2),
            "q3": ("q", 3),
            "Mx": ("M", 0),
            "My": ("M", 1),
            "Mz": ("M", 2),
            "Rx": ("R", 0),
            "Ry": ("R", 1),
            "Rz": ("R", 2),
        }
        return np.column_stack([cols[idx[n][0]][:, idx[n][1]] for n in names])


def half_fields(sol, lay) -> HalfFields:
    """:class:`HalfFields` of a half-rod solution of any structure (cached on it)."""
    cached = sol.cache.get("contact_fields")
    if cached is not None:
        return cached
    from .monitors import half_view

    v = half_view(sol, lay)
    k = n_contacts(sol.coll.bvp)
    breaks = np.array([0.0] + [sol.params[f"contact_s{i}"] for i in range(1, k + 1)] + [0.5])
    forces = np.array([[sol.params[n] for n in force_names(i)] for i in range(k + 1)])
    hf = HalfFields(breaks, v.pp("R"), v.pp("q"), v.pp("M"), forces, sol.params["turns"])
    sol.cache["contact_fields"] = hf
    return hf


def _perp(hf: HalfFields):
    a = symmetry_axis(hf.turns)
    P = np.eye(3) - np.outer(a, a)
    c = np.array([0.0, 0.0, hf.cz])
    return P, c


def gap_minima(hf: HalfFields, rho: float, samples: int = GAP_SAMPLES) -> list[tuple[float, float]]:
    """Interior local minima ``(s, distance)`` of the partner distance ``2 |P (R − C)|``,
    each inside one segment (the contact points, which are segment ends, and the apex never
    count), refined by Newton on ``(P d)·(P d)' = 0``."""
    P, c = _perp(hf)
    out = []
    total = hf.breaks[-1] - hf.breaks[0]
    for a, b in zip(hf.breaks[:-1], hf.breaks[1:], strict=True):
        m = max(8, int(samples * (b - a) / total))
        s = np.linspace(a, b, m + 1)
        w = (hf.R(s) - c) @ P
        dd = np.einsum("ij,ij->i", w, w)
        i = np.flatnonzero((dd[1:-1] < dd[:-2]) & (dd[1:-1] <= dd[2:])) + 1
        for j in i:
            lo, hi, x = s[j - 1], s[j + 1], s[j]
            for _ in range(30):
                w0, w1, w2 = _partner_derivatives(hf, P, c, x)
                g, dg = w0 @ w1, w1 @ w1 + w0 @ w2
                xn = min(max(x - (g / dg if dg > 0 else 0.0), lo), hi)
                step, x = xn - x, xn
                if abs(step) < 1e-12:
                    break
            if x <= a + 1e-9 or x >= b - 1e-9:
                continue  # at a segment end: a contact, the apex or a boundary minimum
            out.append((float(x), 2.0 * float(np.linalg.norm(P @ (hf.R(x) - c)))))
    return out


def _partner_derivatives(
    hf: HalfFields, P: np.ndarray, c: np.ndarray, s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``P d``, ``P t`` and ``P t'`` at ``s`` (``d = R − C``), the tangent and its derivative
    from the frame and moment states (``t = d3(q)``, ``t' = M × t`` on the isotropic rod,
    K0 = 1): the quantities of the tangency condition, more accurate than the derivatives of
    the centreline polynomial (R' = d3 holds at the collocation points only)."""
    q, M = hf.q(s), hf.M(s)
    t = np.array(directors(*q)[2]) / (q @ q)
    return P @ (hf.R(s) - c), P @ t, P @ np.cross(M, t)


NO_MINIMUM_GAP = 1.0
"""``contact_gap`` where the partner distance has no interior minimum (nothing can touch):
finite and above any real gap (distances are below L), so that a minimum born between two
points and already through 2ρ at the second still gives a sign change (event detection skips
NaN intervals; measured at f = 100 beside a degenerating contact: no minimum, then −3e-5
one step later)."""


def contact_gap(hf: HalfFields, rho: float) -> float:
    """Smallest interior local minimum of the partner distance minus 2ρ
    (:data:`NO_MINIMUM_GAP` if there is none)."""
    m = gap_minima(hf, rho)
    return min(d for _, d in m) - 2.0 * rho if m else NO_MINIMUM_GAP


def contact_curvature(hf: HalfFields, i: int) -> float:
    """Half the second derivative of ``|P d|²`` at contact ``i`` (``|P t|² + P d·t'``): > 0
    at a simple contact, 0 where it turns degenerate (CS)."""
    P, c = _perp(hf)
    w0, w1, w2 = _partner_derivatives(hf, P, c, hf.breaks[i])
    return float(w1 @ w1 + w0 @ w2)


# ------------------------------------------------------------------------------------------
# monitors, events, the rebuild hook
def attach(prob: BVP, model: ContactModel, lay) -> None:
    """Contact monitors, events and the rebuild hook on a problem of any structure.

    ``lay`` is the problem's :class:`~rodcont.rod.monitors.Layout`."""
    k = n_contacts(prob)
    rho = model.radius

    def hf(sol):
        return half_fields(sol, lay)

    def gap(sol):
        c = sol.cache.setdefault("rod", {})
        if "contact_gap" not in c:
            c["contact_gap"] = contact_gap(hf(sol), rho)
        return c["contact_gap"]

    prob.add_monitor("contacts", lambda sol: float(k))
    prob.add_monitor("contact_gap", gap)
    prob.add_event("contact_gap", 0.0, kind="CE", action="rebuild")
    for i in range(1, k + 1):
        prob.add_monitor(f"contact_curv{i}", lambda sol, i=i: contact_curvature(hf(sol), i))
        prob.add_event(f"contact_dF{i}", 0.0, kind="CX", action="rebuild")
        prob.add_event(f"contact_curv{i}", 0.0, kind="CS", action="rebuild")
    prob.rebuild = lambda sol, stop: rebuild(model, lay, sol, stop)
    prob.contact_model = model


def rebuild(model: ContactModel, lay, sol, stop) -> Rebuilt | None:
    """The rebuild hook: one contact more at ``CE``, one fewer at ``CX``, two instead of a
    degenerate one at ``CS`` (:func:`split`)."""
    hf = half_fields(sol, lay)
    p = sol.params
    k = n_contacts(sol.coll.bvp)
    contacts = [(p[f"contact_s{i}"], p[f"contact_dF{i}"]) for i in range(1, k + 1)]
    forces = [tuple(f) for f in hf.forces]  # on segments 0..k
    kind = stop.event.kind
    if kind == "CE":
        m = gap_minima(hf, model.radius)
        if not m:
            log.warning(
                "%s: no interior minimum of the partner distance at the located point", stop.label
            )
            return None
        s_new = min(m, key=lambda x: x[1])[0]
        j = int(np.searchsorted(hf.breaks, s_new)) - 1  # old segment that is split
        contacts.insert(j, (s_new, 0.0))
        forces.insert(j + 1, forces[j])  # no jump yet: the new segment has the old force
        log.info("%s: contact %d enters at s = %.6g", stop.label, j + 1, s_new)
    elif kind == "CS":
        i = int(stop.event.monitor.removeprefix("contact_curv"))
        return split(model, lay, sol, hf, i, contacts, forces, stop.label)
    elif kind == "CX":
        i = int(stop.event.monitor.removeprefix("contact_dF"))
        log.info("%s: contact %d leaves at s = %.6g", stop.label, i, contacts[i - 1][0])
        contacts.pop(i - 1)
        forces.pop(i)  # segments i-1 and i merge; the force of i-1 = the one of i (ΔF = 0)
    else:
        return None
    scene_par = {n: p[n] for n in ("turns", "tension", "K3")}
    new = scene_problem(model, len(contacts), scene_par)
    params, guess = _start_of(new, hf, contacts, forces)
    if kind == "CE":  # the new contact's force must grow from 0
        name = f"contact_dF{j + 1}"
        new.orient = lambda cont, pt: float(pt.tangent[cont.coll.free.index(name) + cont.ipar])
        new.entered = name
    else:  # the partner distance at the leaving contact must open
        new.orient = _gap_growth
        new.entered = "contact_gap"
    return Rebuilt(new, params=params, guess=guess, structure={"contacts": len(contacts)})


def _start_of(new: BVP, hf: HalfFields, contacts: list, forces: list) -> tuple[dict, Callable]:
    """Parameters and the state guess of structure ``new`` from the fields ``hf`` of an old
    solution, the new contacts ``[(s_i, ΔF_i)]`` and the segment forces."""
    params = {"force_x": forces[0][0], "force_y": forces[0][1]}
    for i, (s_i, dF) in enumerate(contacts, start=1):
        params[f"contact_s{i}"] = s_i
        params[f"contact_dF{i}"] = dF
        params.update(dict(zip(force_names(i), forces[i], strict=True)))
    breaks = [0.0] + [c[0] for c in contacts] + [0.5]
    seg_range = {
        nm: (breaks[i], breaks[i + 1]) for i, nm in enumerate([s.name for s in new.segments])
    }

    def guess(seg, sigma, profile=None):
        a, b = seg_range[seg]
        states = new.segment(seg).states
        return hf.states(a + (b - a) * np.asarray(sigma, float), states)

    return params, guess


SPLIT_GAP_TOLERANCE = 1e-10
"""A split whose first point has an interior partner distance below 2ρ by more than this
(in L) is refused: measured −2.5e-9 growing to −2.4e-5 along the four-contact branch at
f = 100, where the strands between the point contacts sag below 2ρ (a line contact opening)."""

SPLIT_HALF_WIDTH = 2e-3
"""Half the distance (in s/L) of the two contacts that a degenerate contact splits into, at
the first point of the new structure."""


def split(
    model: ContactModel, lay, sol, hf: HalfFields, i: int, contacts: list, forces: list, label: str
) -> Rebuilt | None:
    """CS: contact ``i`` splits into two at ``s_i ∓ e`` (``e`` = :data:`SPLIT_HALF_WIDTH`).

    At the degenerate point itself the two-contact structure is singular (the two contacts
    coincide) and no two-contact solution with separated contacts exists at its ``n``: along
    the new branch ``n − n_CS ∝ e²``. So the first point is found at fixed ``e`` with ``n``
    free (a small problem solved here: the two-contact structure plus ``s_{i+1} − s_i = 2e``),
    then handed to the run at its own ``n``, where the two-contact structure is regular.
    """
    from ..collocation import Collocation
    from ..continuation import Continuer, Settings
    from ..correctors import NewtonCorrector

    s_c, dF = contacts[i - 1]
    e = SPLIT_HALF_WIDTH
    P, c = _perp(hf)
    w = P @ (hf.R(s_c) - c)
    nhat = w / np.linalg.norm(w)
    new_contacts = contacts[: i - 1] + [(s_c - e, 0.5 * dF), (s_c + e, 0.5 * dF)] + contacts[i:]
    new_forces = forces[:i] + [tuple(np.asarray(forces[i - 1]) - 0.5 * dF * nhat)] + forces[i:]
    p = sol.params
    scene_par = {n: p[n] for n in ("turns", "tension", "K3")}
    k = len(new_contacts)
    tmp = contact_problem(model, k, scene_par)
    tmp.add_parameter("split_half_width", e)
    tmp.add_conditions(
        "split",
        lambda a, b, q: [q[f"contact_s{i + 1}"] - q[f"contact_s{i}"] - 2 * q["split_half_width"]],
    )
    params, guess = _start_of(tmp, hf, new_contacts, new_forces)
    for n, v in params.items():
        tmp.parameters[n] = float(v)
    coll = Collocation(tmp, sol.coll.ntst, sol.coll.ncol, ["split_half_width", "turns", *tmp.free])
    cont = Continuer(coll, NewtonCorrector(1e-9, 12), Settings("split_half_width"), tmp.parameters)
    u0 = coll.from_function(
        cont.mesh,
        [lambda sg, nm=sg.name: guess(nm, sg) for sg in tmp.segments],
        [tmp.parameters[f] for f in coll.free],
    )
    try:
        pt = cont.start(u0)
    except Exception as err:  # noqa: BLE001 - any failure: the branch ends at CS
        log.warning(
            "%s: the split of contact %d did not converge (%s); the branch ends here", label, i, err
        )
        return None
    sol2 = cont.solution(pt)
    lay2 = model.layout_for(tmp)
    hf2 = half_fields(sol2, lay2)
    q = sol2.params
    contacts2 = [(q[f"contact_s{j}"], q[f"contact_dF{j}"]) for j in range(1, k + 1)]
    forces2 = [tuple(f) for f in hf2.forces]
    log.info(
        "%s: contact %d splits: s = %.6g, %.6g (ΔF = %.4g, %.4g) at n = %.10g (n at CS %.10g)",
        label,
        i,
        contacts2[i - 1][0],
        contacts2[i][0],
        contacts2[i - 1][1],
        contacts2[i][1],
        q["turns"],
        p["turns"],
    )
    gap = contact_gap(hf2, model.radius)
    if gap < -SPLIT_GAP_TOLERANCE:
        log.warning(
            "%s: after the split of contact %d the partner distance dips below 2ρ "
            "between the contacts (gap %.3g): the contact region is turning into a "
            "line contact (not modelled); the branch ends",
            label,
            i,
            gap,
        )
        return None
    if min(c[1] for c in contacts2) < 0:
        log.warning(
            "%s: the split of contact %d gives a contact force ΔF < 0 (%s): not a "
            "split into two point contacts (a line contact may open here); the branch "
            "ends",
            label,
            i,
            ", ".join(f"{c[1]:.4g}" for c in contacts2),
        )
        return None
    new = scene_problem(model, k, {**scene_par, "turns": q["turns"]})
    params2, guess2 = _start_of(new, hf2, contacts2, forces2)
    params2["turns"] = q["turns"]
    width = (f"contact_s{i}", f"contact_s{i + 1}")

    def orient(cont, pt):  # the two contacts separate
        a, b = (cont.coll.free.index(n) + cont.ipar for n in width)
        return float(pt.tangent[b] - pt.tangent[a])

    new.orient = orient
    return Rebuilt(new, params=params2, guess=guess2, structure={"contacts": k})


def _gap_growth(cont, pt, eps: float = 1e-4) -> float:
    """Derivative of ``contact_gap`` along the tangent of ``pt`` (central difference)."""
    fn = next(m.fn for m in cont.coll.bvp.monitors if m.name == "contact_gap")
    vals = [
        fn(Solution(cont.coll, pt.u + h * pt.tangent, cont.p_fixed, pt.mesh)) for h in (eps, -eps)
    ]
    return (vals[0] - vals[1]) / (2 * eps)


def _start_margin(problem: BVP, pt) -> None:
    """Keep the event of the quantity that starts the new structure at 0 (the new ΔF, or the
    gap of the contact that left) from firing at the start.

    On the new discretisation that quantity is 0 only to the discretisation error (the point
    is carried onto new segments and re-converged; measured: ΔF = −9e-6 against 150 for the
    other contact), and a first step that starts on the wrong side of 0 would cross it at
    once and undo the structure change. The event's value is moved to twice the start value
    when the start is past 0 (a shift of the order of the discretisation error).
    """
    name = getattr(problem, "entered", None)
    if name is None:
        return
    v = pt.params.get(name, pt.monitors.get(name))
    if v is None or not np.isfinite(v) or v >= 0:
        return
    for ev in problem.events:
        if ev.monitor == name and ev.value == 0.0:
            ev.value = 2.0 * float(v)
            log.info(
                "%s starts at %.3g (discretisation error): its event value is set to twice that",
                name,
                v,
            )


class ContactRun(Run):
    """A :class:`~rodcont.run.Run` that starts a rebuilt contact structure on its admissible
    side.

    The run continues a rebuilt problem "in the same direction" of the continuation
    parameter. At a contact event that is the wrong side as often as not: on the clamped rod
    the contact-free branch reaches CE with ``n`` decreasing, and the one-contact branch with
    ``ΔF ≥ 0`` leaves CE with ``n`` increasing (the branches cross transversally; each has an
    admissible half). A problem with an ``orient(continuer, point)`` attribute (set by
    :func:`rebuild`: the growth of the new contact's ``ΔF``, or of the gap at a contact that
    left) is started the other way when that growth is negative.
    """

    def continuer(self, problem: BVP, settings):
        cont = super().continuer(problem, settings)
        orient = getattr(problem, "orient", None)
        if orient is not None:
            base = cont.start

            def start(u, direction=1.0):
                pt = base(u, direction)
                if orient(cont, pt) < 0:
                    log.info(
                        "%s: the admissible side is against the old direction: turning back",
                        problem.name,
                    )
                    pt = base(pt.u, -direction)
                _start_margin(problem, pt)
                return pt

            cont.start = start
        return cont


def scene_problem(model: ContactModel, k: int, params: dict[str, float]) -> BVP:
    """The ``k``-contact structure with monitors, events and hook (k = 0: the scene's own
    contact-free half rod, built by ``model.base``)."""
    if k == 0:
        prob = model.base(params)
    else:
        prob = contact_problem(model, k, params)
        lay = model.layout_for(prob)
        model.finish(prob, lay)
        attach(prob, model, lay)
    return prob
