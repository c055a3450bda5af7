"""What a boundary-value problem is: segments, parameters, conditions, integrals, monitors.

A problem is *grown* (as in COCO's construction paradigm) by adding pieces to a :class:`BVP`:

* segments: states ``x(σ)``, ``σ ∈ [0, 1]``, with ``dx/ds = f(s, x, p)`` in the segment's own
  arc length ``s = ℓ σ``; the length scale ``ℓ`` is a number or an expression of the parameters
  (an unknown segment length for contact problems);
* conditions: any number of zero functions ``g(a, b, p) = 0`` of the segment end values
  (boundary conditions, interface conditions gluing segments, non-separated conditions);
* integral constraints ``Σ_seg ∫ h(s, x, p) ds = 0``;
* monitors: named scalar functions of a computed solution (numeric, evaluated at every point).

The callables receive dictionaries of CasADi symbols keyed by name (``SX`` for right-hand
sides, integrands and lengths, evaluated per interval; ``MX`` for conditions, on the end
values of the whole discretisation), so that a user's boundary condition is a one-line
library call::

    prob.add_conditions("clamp", lambda a, b, p: [a["theta"], b["theta"]])
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .events import Event

Expr = Any  # a CasADi SX or MX expression, or a float
RhsFn = Callable[[Expr, Mapping[str, Expr], Mapping[str, Expr]], Sequence[Expr]]
ConditionFn = Callable[["EndValues", "EndValues", Mapping[str, Expr]], Sequence[Expr]]
IntegrandFn = Callable[[Expr, Mapping[str, Expr], Mapping[str, Expr]], Expr]
MonitorFn = Callable[[Any], float]
GuessFn = Callable[[np.ndarray, Mapping[str, float]], np.ndarray]


class ProblemError(ValueError):
    """A problem definition that cannot be discretised (bad names, wrong counts...)."""


@dataclass
class Segment:
    """One piece of the domain, ``σ ∈ [0, 1]``, with its own states and length scale."""

    name: str
    states: list[str]
    rhs: RhsFn
    length: float | Callable[[Mapping[str, Expr]], Expr] = 1.0
    guess: GuessFn | None = None
    ntst: int | None = None  # mesh intervals when the discretisation does not say
    algebraic: list[str] = field(default_factory=list)  # index-1 unknowns at the stage points

    @property
    def n(self) -> int:
        """Number of (differential) states."""
        return len(self.states)

    @property
    def nz(self) -> int:
        """Number of algebraic unknowns."""
        return len(self.algebraic)


@dataclass
class Condition:
    name: str
    fn: ConditionFn


@dataclass
class Integral:
    name: str
    fn: IntegrandFn
    segments: list[str] | None = None


@dataclass
class Monitor:
    name: str
    fn: MonitorFn
    at_labels_only: bool = False


class EndValues(Mapping):
    """Symbols of the states at one end (σ = 0 or σ = 1) of every segment.

    ``v["theta"]`` works when the state name is unique across segments; ``v["seg", "theta"]``
    always works.
    """

    def __init__(self, per_segment: dict[str, dict[str, Expr]]):
        self._seg = per_segment
        self._flat: dict[str, Expr] = {}
        counts: dict[str, int] = {}
        for vals in per_segment.values():
            for k, v in vals.items():
                counts[k] = counts.get(k, 0) + 1
                self._flat[k] = v
        self._ambiguous = {k for k, c in counts.items() if c > 1}

    def __getitem__(self, key):
        if isinstance(key, tuple):
            seg, state = key
            return self._seg[seg][state]
        if key in self._ambiguous:
            raise ProblemError(
                f"state {key!r} exists in several segments; write v[segment, {key!r}]"
            )
        if key not in self._flat:
            raise ProblemError(f"unknown state {key!r}; known: {sorted(self._flat)}")
        return self._flat[key]

    def __iter__(self):
        return iter(self._flat)

    def __len__(self) -> int:
        return len(self._flat)

    def segment(self, name: str) -> dict[str, Expr]:
        return self._seg[name]


@dataclass
class BVP:
    """A boundary-value problem built from segments, conditions, integrals and monitors.

    Parameters
    ----------
    name
        Problem name (used in output metadata).
    parameters
        Names and initial values of all parameters.
    free
        Parameters that are unknowns besides the continuation parameter (e.g. a reaction force).
    """

    name: str
    parameters: dict[str, float] = field(default_factory=dict)
    free: list[str] = field(default_factory=list)
    segments: list[Segment] = field(default_factory=list)
    conditions: list[Condition] = field(default_factory=list)
    integrals: list[Integral] = field(default_factory=list)
    monitors: list[Monitor] = field(default_factory=list)
    metadata: dict[str, Any] = field(default_factory=dict)  # copied into summary.json
    # events of the problem itself (e.g. a contact entering), beside the run's
    events: list[Any] = field(default_factory=list)
    # structure change: rebuild(solution, stop) -> Rebuilt | None (see rodcont.run)
    rebuild: Callable[..., Any] | None = None
    structure: dict[str, Any] = field(default_factory=dict)  # recorded per branch
    # called with every discretisation of the problem once it is built: monitors compile
    # their helpers there, so that the cost counts as set-up, not as the first point's
    on_discretise: list[Callable[[Any], None]] = field(default_factory=list)

    # -- growing the problem -------------------------------------------------------------
    def add_parameter(self, name: str, value: float = 0.0, free: bool = False) -> BVP:
        if name in self.parameters:
            raise ProblemError(f"parameter {name!r} defined twice")
        self.parameters[name] = float(value)
        if free:
            self.free.append(name)
        return self

    def add_segment(
        self,
        name: str,
        states: Sequence[str],
        rhs: RhsFn,
        length: float | Callable[[Mapping[str, Expr]], Expr] = 1.0,
        guess: GuessFn | None = None,
        ntst: int | None = None,
        algebraic: Sequence[str] | None = None,
    ) -> Segment:
        """Add a segment; ``rhs(s, x, p)`` returns ``dx/ds`` in the order of ``states``.

        ``guess(sigma, p)`` returns an array ``(len(sigma), n)`` of starting values (or
        ``(len(sigma), n + len(algebraic))``, the algebraic unknowns' after the states').
        ``algebraic``: names of index-1 algebraic unknowns ``z(s)`` (e.g. a distributed
        contact pressure): they have no derivative and no end values, exist only at the Gauss
        points, and ``rhs`` then returns the derivatives of the states followed by one residual
        ``g(s, x, z, p) = 0`` per algebraic unknown (``x`` holds both kinds by name), imposed
        at every Gauss point. ``∂g/∂z`` must be nonsingular (index 1).
        ``ntst``: the segment's number of mesh intervals where the discretisation gives none
        for it (:class:`~rodcont.collocation.Collocation`'s ``ntst`` a mapping without this
        segment, or ``None``).
        """
        if any(s.name == name for s in self.segments):
            raise ProblemError(f"segment {name!r} defined twice")
        algebraic = list(algebraic or [])
        if len(set(states) | set(algebraic)) != len(states) + len(algebraic):
            raise ProblemError(
                f"segment {name!r}: repeated state names {list(states)} (algebraic {algebraic})"
            )
        if ntst is not None and (isinstance(ntst, bool) or not isinstance(ntst, int) or ntst < 1):
            raise ProblemError(f"segment {name!r}: ntst must be an integer >= 1, got {ntst!r}")
        seg = Segment(name, list(states), rhs, length, guess, ntst, algebraic)
        self.segments.append(seg)
        return seg

    def add_conditions(self, name: str, fn: ConditionFn) -> BVP:
        """Add zero functions ``fn(a, b, p) -> [g1, g2, ...]`` of the segment end values."""
        self.conditions.append(Condition(name, fn))
        return self

    def glue(
        self, first: str, second: str, states: Sequence[str] | None = None, name: str | None = None
    ) -> BVP:
        """Continuity from the end of segment ``first`` to the start of ``second``:
        ``x_first(σ=1) = x_second(σ=0)`` for ``states`` (default: every state the two share).

        A jump is not continuity: write it with :meth:`add_conditions`, e.g.
        ``lambda a, b, p: [b["left", "F"] - a["right", "F"] - p["dF"]]``.
        """
        s1, s2 = self.segment(first), self.segment(second)
        shared = [x for x in s1.states if x in s2.states] if states is None else list(states)
        missing = [x for x in shared if x not in s1.states or x not in s2.states]
        if missing or not shared:
            raise ProblemError(
                f"glue({first!r}, {second!r}): states {missing or shared} are "
                f"not in both segments ({s1.states} / {s2.states})"
            )
        return self.add_conditions(
            name or f"glue {first}->{second}",
            lambda a, b, p: [b[first, x] - a[second, x] for x in shared],
        )

    def add_integral(
        self, name: str, fn: IntegrandFn, segments: Sequence[str] | None = None
    ) -> BVP:
        """Add the constraint ``Σ_seg ∫ fn(s, x, p) ds = 0`` (physical arc length)."""
        self.integrals.append(Integral(name, fn, None if segments is None else list(segments)))
        return self

    def add_monitor(self, name: str, fn: MonitorFn, at_labels_only: bool = False) -> BVP:
        """Add a named scalar ``fn(solution) -> float`` recorded at every point.

        ``at_labels_only`` monitors (expensive diagnostics) are evaluated at labelled points only.
        """
        if any(m.name == name for m in self.monitors) or name in self.parameters:
            raise ProblemError(f"monitor name {name!r} already used")
        self.monitors.append(Monitor(name, fn, at_labels_only))
        return self

    def add_event(
        self, monitor: str, value: float = 0.0, kind: str = "UZ", action: str | None = None
    ) -> BVP:
        """Locate where ``monitor`` (a per-point monitor or a parameter) crosses ``value``,
        label it ``kind``; ``action`` ``"stop"`` ends the branch there, ``"rebuild"`` hands
        the located point to :attr:`rebuild` for the problem of the new structure."""
        self.events.append(Event(monitor, float(value), kind=kind, action=action))
        return self

    # -- queries -------------------------------------------------------------------------
    def segment(self, name: str) -> Segment:
        for s in self.segments:
            if s.name == name:
                return s
        raise ProblemError(f"unknown segment {name!r}")

    def check(self) -> None:
        if not self.segments:
            raise ProblemError(f"problem {self.name!r} has no segment")
        for p in self.free:
            if p not in self.parameters:
                raise ProblemError(f"free parameter {p!r} is not a parameter")

    def symbols(self) -> tuple[dict[str, ca.SX], ca.SX]:
        """Parameter symbols by name and stacked in definition order."""
        names = list(self.parameters)
        vec = ca.SX.sym("p", len(names))
        return {n: vec[i] for i, n in enumerate(names)}, vec
