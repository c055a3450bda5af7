"""Rod scenes: factories that grow a :class:`~rodcont.bvp.BVP` from the rod/load/units sections.

``REGISTRY`` maps scene names to factories (picked up by :mod:`rodcont.problems`). Each factory
builds only the unknowns of the effects it asks for:

* ``planar_elastica``: states ``θ, m, x, y``; parameters ``P`` (compression), ``Q`` (free lateral
  reaction). No frame, no twist.
* ``twisted_rod``: the magnetic-tweezer rod (both ends clamped on the z axis, the end at
  ``s = L`` sliding along z under the tension, its frame turned by ``turns``). States
  :data:`rodcont.rod.model.STATES`; parameters ``turns``, ``tension``, ``K3``, the free lateral
  force components ``force_x``, ``force_y`` and, per formulation:

  - ``half`` (isotropic, the default): the symmetric half rod ``[0, L/2]`` with the π-rotation
    conditions at the midpoint. The straight → buckled branch point is simple here. States
    :data:`rodcont.rod.model.HALF_STATES`: the centreline is not collocated (it feeds no
    equation); its one condition, the midpoint on the symmetry axis, is an integral constraint.
  - ``full`` isotropic (a check): two segments ``[0, L/2]``, ``[L/2, L]``, the phase condition
    ``R(L/2)·b = 0`` fixing the rotation about ``e_z`` and its unfolding, a point force
    ``phase_force · b`` at the midpoint (free; zero at every solution, checked as a monitor of
    accuracy).
  - ``full`` anisotropic (``rod.bending_stiffness_2`` given): one segment; extra parameter
    ``K2``. No symmetry to remove; both bending modes' branch points are simple.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..bvp import BVP
from . import boundary
from .contact import ContactModel, ContactRun, attach, segment_force
from .model import (
    HALF_STATES,
    PLANAR_STATES,
    STATES,
    planar_rhs,
    rod_rhs,
    straight_states,
)
from .monitors import Layout, add_rod_monitors
from .units import scene_values

FORMULATIONS = ("half", "full")


def _straight_guess(offset: float, ell: float) -> Callable:
    def guess(sigma, p):
        X = straight_states(offset + ell * np.asarray(sigma, float), p["turns"], p["K3"], 1.0)
        return X[:, 3:]  # q, M (the centreline is not collocated)

    return guess


def twisted_rod(
    rod: dict | None = None,
    load: dict | None = None,
    units: dict | None = None,
    turns: float = 0.0,
    contact: dict | None = None,
) -> BVP:
    """The magnetic-tweezer twisted rod (see the module docstring).

    Parameters
    ----------
    rod
        ``length``, ``bending_stiffness`` (K0), ``twist_stiffness`` (K3),
        ``bending_stiffness_2`` (K2; absent = isotropic), ``formulation``
        (``half`` | ``full``; default ``half`` if isotropic, ``full`` otherwise).
    load
        ``tension`` (f).
    units
        See :mod:`rodcont.rod.units`.
    turns
        Starting end rotation (turns).
    contact
        ``radius`` (ρ, in the scene's length unit): self-contact between mirror partners
        (:mod:`rodcont.rod.contact`; half formulation only). Absent: no contact unknowns,
        monitors or events.

    Returns
    -------
    BVP
        Scaled to ``K0 = L = 1``; the scales are in the attribute ``units``.

    Raises
    ------
    ValueError
        For an impossible combination (the message names the key).
    """
    rod = dict(rod or {})
    if rod.get("radius") is not None:
        raise ValueError(
            "rod.radius is now contact.radius (the cross-section radius switches self-contact on)"
        )
    contact = {k: v for k, v in dict(contact or {}).items() if v is not None}
    if contact:
        unknown = set(contact) - {"radius"}
        if unknown or "radius" not in contact:
            raise ValueError(f"contact: expected {{radius: RHO}}, got {contact!r}")
        if not float(contact["radius"]) > 0:
            raise ValueError(f"contact.radius must be > 0, got {contact['radius']}")
        rod["radius"] = contact["radius"]  # scaled with the rod's length unit
    sc, val = scene_values(rod, load, units)
    aniso = val["K2"] is not None
    form = rod.get("formulation") or ("full" if aniso else "half")
    if form not in FORMULATIONS:
        raise ValueError(f"rod.formulation must be one of {list(FORMULATIONS)}, got {form!r}")
    if contact and form != "half":
        raise ValueError(
            "contact: self-contact is modelled between mirror partners of the "
            "symmetric half rod only; it needs rod.formulation: half (isotropic "
            f"section), got {form!r}"
        )
    if aniso and form == "half":
        raise ValueError(
            "rod.formulation: 'half' needs an isotropic section (the π-rotation "
            "symmetry); with rod.bending_stiffness_2 use 'full'"
        )
    params = {"turns": float(turns), "tension": val["tension"], "K3": val["K3"]}
    if aniso:
        params["K2"] = val["K2"]
    params.update({"force_x": 0.0, "force_y": 0.0})
    free = ["force_x", "force_y"]
    layout_name = form if (aniso or form == "half") else "full2"
    if layout_name == "full2":
        params["phase_force"] = 0.0
        free.append("phase_force")
    name = {
        "half": "twisted_rod_half",
        "full": "twisted_rod_full_anisotropic",
        "full2": "twisted_rod_full",
    }[layout_name]
    prob = BVP(name, parameters=params, free=free)

    def stiffness(p):
        return (1.0, p["K2"] if aniso else 1.0, p["K3"])

    def force(p):
        return (p["force_x"], p["force_y"], p["tension"])

    def force_left(p):  # full2: the unfolding point force at the midpoint
        _, b = boundary.axis(p["turns"])
        mu = p["phase_force"]
        return (p["force_x"] + mu * b[0], p["force_y"] + mu * b[1], p["tension"])

    def force_of_segment(p, si):  # numbers in, numbers out: the monitors' force
        if layout_name == "half":  # also the segments of the contact structures
            return segment_force(p, si)
        return (force_left if layout_name == "full2" and si == 0 else force)(p)

    if layout_name == "half":
        prob.add_segment(
            "rod",
            HALF_STATES,
            rod_rhs(stiffness, force),
            length=0.5,
            guess=_straight_guess(0.0, 0.5),
        )
        prob.add_conditions("clamp", lambda a, b, p: boundary.clamp_origin(a))
        prob.add_conditions("symmetry", lambda a, b, p: boundary.midpoint_symmetry(b, p, force(p)))
        prob.add_integral("midpoint_on_axis", boundary.on_symmetry_axis)
    elif layout_name == "full":
        prob.add_segment(
            "rod", STATES, rod_rhs(stiffness, force), length=1.0, guess=_straight_guess(0.0, 1.0)
        )
        prob.add_conditions("clamp", lambda a, b, p: boundary.clamp_origin(a))
        prob.add_conditions("tweezer", lambda a, b, p: boundary.tweezer_end(b, p))
        for name, fn in boundary.end_on_axis():
            prob.add_integral(name, fn)
    else:
        prob.add_segment(
            "left",
            STATES,
            rod_rhs(stiffness, force_left),
            length=0.5,
            guess=_straight_guess(0.0, 0.5),
        )
        prob.add_segment(
            "right", STATES, rod_rhs(stiffness, force), length=0.5, guess=_straight_guess(0.5, 0.5)
        )
        prob.add_conditions("clamp", lambda a, b, p: boundary.clamp_origin(a, "left"))
        prob.add_conditions("junction", lambda a, b, p: boundary.junction(b, a, "left", "right"))
        prob.add_conditions("tweezer", lambda a, b, p: boundary.tweezer_end(b, p, "right"))
        prob.add_integral(*boundary.phase_condition())
        for name, fn in boundary.end_on_axis():
            prob.add_integral(name, fn)
    units_block = sc.block({k: v for k, v in val.items() if v is not None})

    def finish(pr: BVP, lay: Layout) -> None:
        add_rod_monitors(pr, lay, isotropic=not aniso, scales=sc)
        if not sc.trivial:
            unit = "pN" if sc.system == "physical" else "user"
            pr.add_monitor(f"tension_{unit}", lambda sol: sol.params["tension"] * sc.force)
        pr.layout = lay
        pr.units = units_block
        pr.metadata["units"] = pr.units

    lay = Layout(layout_name, force_of_segment, stiffness, 1.0)
    finish(prob, lay)
    if contact:

        def base(p):
            return twisted_rod(
                rod={k: v for k, v in rod.items() if k != "radius"},
                load=load,
                units=units,
                turns=p["turns"],
                contact=contact,
            )

        model = ContactModel(
            val["radius"],
            stiffness,
            finish,
            base,
            lambda pr: Layout("half", force_of_segment, stiffness, 1.0),
        )
        prob.structure = {"contacts": 0}
        attach(prob, model, lay)
        prob.run_class = ContactRun
    return prob


twisted_rod.accepts_scene = True


def planar_elastica(
    rod: dict | None = None, load: dict | None = None, units: dict | None = None, P: float = 0.0
) -> BVP:
    """The clamped–clamped planar elastica as a rod scene (states ``θ, m, x, y``).

    Parameters
    ----------
    rod
        ``length`` and ``bending_stiffness`` only (the internal scaling); twist, second bending
        stiffness and radius are not effects of this scene.
    load
        ``tension``: sets the starting ``P = −f L²/K0`` (compression positive).
    units
        See :mod:`rodcont.rod.units`.
    P
        Starting compression (used when ``load.tension`` is absent).

    Returns
    -------
    BVP
        Parameters ``P`` and ``Q`` (free lateral reaction); monitors ``end_shortening``,
        ``midpoint_deflection``, ``end_moment``, ``energy``.
    """
    rod = dict(rod or {})
    for key in ("twist_stiffness", "bending_stiffness_2", "radius"):
        if rod.get(key) is not None:
            raise ValueError(f"rod.{key} is not an effect of the planar_elastica scene")
    if rod.get("formulation") not in (None, "full"):
        raise ValueError("rod.formulation: the planar_elastica scene has only 'full'")
    load = dict(load or {})
    sc, val = scene_values(rod, load, units)
    P0 = -val["tension"] if load.get("tension") is not None else float(P)
    prob = BVP("planar_elastica", parameters={"P": P0, "Q": 0.0}, free=["Q"])

    def guess(sigma, p):
        sigma = np.asarray(sigma, float)
        z = 0 * sigma
        return np.column_stack([z, z, sigma, z])

    prob.add_segment("rod", PLANAR_STATES, planar_rhs, length=1.0, guess=guess)
    prob.add_conditions("clamped", lambda a, b, p: [a["theta"], a["x"], a["y"], b["theta"], b["y"]])
    prob.add_monitor("end_shortening", lambda sol: 1.0 - sol.end("x"))
    prob.add_monitor("midpoint_deflection", lambda sol: sol.at(0.5, "y"))
    prob.add_monitor("end_moment", lambda sol: sol.start("m"))
    prob.add_monitor("energy", lambda sol: sol.integral(lambda s, x, p: 0.5 * x["m"] ** 2))
    prob.units = sc.block({"P": P0})
    return prob


planar_elastica.accepts_scene = True

REGISTRY: dict[str, Callable[..., BVP]] = {
    "twisted_rod": twisted_rod,
    "planar_elastica": planar_elastica,
}

__all__ = ["REGISTRY", "planar_elastica", "twisted_rod"]
