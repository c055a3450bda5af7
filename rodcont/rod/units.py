"""Units of the rod scenes: user values → the internal scaling ``K0 = L = 1``, and back.

Two systems (config section ``units.system``):

* ``dimensionless`` (default): ``rod.length`` (default 1), ``rod.bending_stiffness`` (K0,
  default 1), ``rod.twist_stiffness`` (K3, default 1.5 K0), ``rod.bending_stiffness_2``,
  ``contact.radius`` (passed in as ``rod.radius`` by the scene), ``load.tension`` (default
  10 K0/L²) in any consistent units;
* ``physical``: forces in pN, lengths in nm, stiffnesses in pN·nm²; ``K0`` either as
  ``rod.bending_stiffness`` or as ``K0 = A kT`` from ``units.persistence_length_nm`` (A, nm) and
  ``units.kT_pN_nm`` (kT, pN·nm; no default: it depends on the experiment's temperature).
  ``rod.length`` and ``load.tension`` are required.

Internally lengths are in units of ``L``, stiffnesses of ``K0``, forces of ``K0/L²``, moments
(torque) of ``K0/L`` and energies of ``K0/L``. Turns are the same in both systems.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

DEFAULT_TENSION = 10.0  # f L²/K0
DEFAULT_TWIST_RATIO = 1.5  # K3/K0


@dataclass(frozen=True)
class Scales:
    """Conversion between internal (``K0 = L = 1``) and user values.

    Attributes
    ----------
    system
        ``"dimensionless"`` or ``"physical"``.
    length
        ``L`` in user length units (nm if physical).
    stiffness
        ``K0`` in user units (pN·nm² if physical).
    kT
        ``k_B T`` in pN·nm (physical only, when given).
    """

    system: str
    length: float
    stiffness: float
    kT: float | None = None

    @property
    def force(self) -> float:
        """User force per internal force unit, ``K0/L²``."""
        return self.stiffness / self.length**2

    @property
    def moment(self) -> float:
        """User moment (torque, energy) per internal unit, ``K0/L``."""
        return self.stiffness / self.length

    @property
    def trivial(self) -> bool:
        """True when user and internal values coincide."""
        return self.system == "dimensionless" and self.length == 1 and self.stiffness == 1

    def block(self, internal: dict[str, float]) -> dict[str, Any]:
        """A ``units`` description (both systems) for summaries and plots."""
        out: dict[str, Any] = {
            "system": self.system,
            **asdict(self),
            "force_unit": self.force,
            "moment_unit": self.moment,
            "internal": dict(internal),
        }
        if self.system == "physical":
            out["labels"] = {
                "length": "nm",
                "force": "pN",
                "moment": "pN nm",
                "stiffness": "pN nm^2",
            }
        return out


def _positive(sect: dict, key: str, where: str, default: float | None) -> float | None:
    v = sect.get(key, default)
    if v is None:
        return None
    v = float(v)
    if not v > 0:
        raise ValueError(f"{where}.{key} must be > 0, got {v}")
    return v


def scene_values(
    rod: dict | None, load: dict | None, units: dict | None
) -> tuple[Scales, dict[str, float | None]]:
    """Scales and the internal values ``tension, K3, K2, radius`` of a rod scene.

    Parameters
    ----------
    rod, load, units
        The config sections (only the keys the user gave).

    Returns
    -------
    scales, values
        ``values`` has ``tension`` (f L²/K0), ``K3`` (K3/K0), ``K2`` (K2/K0 or None),
        ``radius`` (ρ/L or None).

    Raises
    ------
    ValueError
        Naming the key of a missing or impossible value.
    """
    rod, load, units = dict(rod or {}), dict(load or {}), dict(units or {})
    system = units.get("system", "dimensionless")
    if system not in ("dimensionless", "physical"):
        raise ValueError(f"units.system must be 'dimensionless' or 'physical', got {system!r}")
    kT = _positive(units, "kT_pN_nm", "units", None)
    A = _positive(units, "persistence_length_nm", "units", None)
    if system == "physical":
        for sect, key, name in ((rod, "length", "rod.length"), (load, "tension", "load.tension")):
            if sect.get(key) is None:
                raise ValueError(f"{name} is required with units.system: physical")
        L = _positive(rod, "length", "rod", None)
        K0 = _positive(rod, "bending_stiffness", "rod", None)
        if K0 is None:
            if A is None:
                raise ValueError(
                    "units.system: physical needs rod.bending_stiffness (pN nm^2) "
                    "or units.persistence_length_nm with units.kT_pN_nm"
                )
            if kT is None:
                raise ValueError(
                    "units.kT_pN_nm is required to convert "
                    "units.persistence_length_nm into K0 = A kT"
                )
            K0 = A * kT
        elif A is not None and kT is not None and abs(A * kT - K0) > 1e-9 * K0:
            raise ValueError(
                f"rod.bending_stiffness = {K0} contradicts "
                f"units.persistence_length_nm x units.kT_pN_nm = {A * kT}"
            )
    else:
        if A is not None:
            raise ValueError("units.persistence_length_nm needs units.system: physical")
        L = _positive(rod, "length", "rod", 1.0)
        K0 = _positive(rod, "bending_stiffness", "rod", 1.0)
    sc = Scales(system, L, K0, kT)
    f = load.get("tension", DEFAULT_TENSION * sc.force)
    if f is None or float(f) < 0:
        raise ValueError(f"load.tension must be >= 0, got {f}")
    K3 = _positive(rod, "twist_stiffness", "rod", DEFAULT_TWIST_RATIO * K0)
    K2 = _positive(rod, "bending_stiffness_2", "rod", None)
    rho = _positive(rod, "radius", "rod", None)
    values = {
        "tension": float(f) / sc.force,
        "K3": K3 / K0,
        "K2": None if K2 is None else K2 / K0,
        "radius": None if rho is None else rho / L,
    }
    return sc, values
