"""The run: every branch of every problem of one continuation run, and the structure changes
between them.

A :class:`~rodcont.continuation.Continuer` follows the branches of one discretised problem. A
run may need several problems: when a contact enters, the rod gets another segment, another
unknown force and other conditions. An event with ``action="rebuild"`` ends the branch at the
located point; the :class:`Run` hands that point to the problem's rebuild hook
(:attr:`rodcont.bvp.BVP.rebuild`), which returns the problem of the new structure
(:class:`Rebuilt`); the point is carried over (:func:`carry`: states interpolated onto the new
segments, new unknowns initialised, then re-converged at the event's parameter value) and the
continuation resumes in the same direction. The run owns what spans problems: the result files,
branch ids and labels (one :class:`~rodcont.results.ResultWriter`), the statistics, and the
transitions (in ``summary.json``).

A rebuild hook, for a wall that a beam's midpoint touches::

    def rebuild(sol, stop):            # sol: Solution at the located point, stop: its Stop
        if stop.event.kind == "CE":    # contact enters: split the beam at the contact
            return Rebuilt(contact_problem(), pieces={"left": ("beam", 0.0, 0.5),
                                                      "right": ("beam", 0.5, 1.0)},
                           params={"N": 0.0}, structure={"contacts": 1})
        return None                    # no rebuild: the branch ends there
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .bvp import BVP, ProblemError
from .continuation import Continuer, Settings, Stats, SwitchSettings
from .profiles import Profile
from .results import Branch, Point, ResultWriter, Stop

log = logging.getLogger(__name__)

Piece = tuple[str, float, float]  # (old segment, σ at the new segment's start, σ at its end)
MakeContinuer = Callable[[BVP, Settings, ResultWriter, Stats], Continuer]


@dataclass
class Rebuilt:
    """What a rebuild hook returns: the problem of the new structure and how to start it.

    Attributes
    ----------
    problem
        The new problem (its parameters not given in ``params`` are set to the located
        point's values where the names agree).
    pieces
        For each new segment, the old segment and σ-range it is taken from (σ₀ > σ₁ runs the
        old segment backwards); a new segment not listed takes the old segment of its name,
        whole.
    defaults
        Starting values of states that the old segment does not have (a number, or a
        function of the new segment's σ).
    params
        Starting values of parameters, e.g. a new contact force ``{"N": 0.0}``.
    guess
        Instead of ``pieces``: ``guess(segment, sigma, profile) -> (len(sigma), n)`` for the new
        segment's states, given the old solution's :class:`~rodcont.profiles.Profile`.
    structure
        A description of the structure (e.g. ``{"contacts": 1}``), recorded with the branch.
    seeded
        The hook has given every segment of ``problem`` its starting guess (e.g. from the old
        solution); ``pieces``, ``defaults`` and ``guess`` are then not used.
    """

    problem: BVP
    pieces: Mapping[str, Piece] = field(default_factory=dict)
    defaults: Mapping[str, float | Callable[[np.ndarray], np.ndarray]] = field(default_factory=dict)
    params: Mapping[str, float] = field(default_factory=dict)
    guess: Callable[[str, np.ndarray, Profile], np.ndarray] | None = None
    structure: Mapping[str, Any] | None = None
    seeded: bool = False  # the problem's own segment guesses start it (set by the hook)


def carry(
    profile: Profile, params: Mapping[str, float], cont: Continuer, rb: Rebuilt
) -> np.ndarray:
    """The unknown vector of ``cont``'s discretisation from an old solution's profile, as
    :class:`Rebuilt` says (states by name from the old segments, new ones from ``defaults``,
    free parameters from ``rb.params``, else the old point's, else the problem's)."""
    coll = cont.coll
    fns = []
    hook = rb.guess  # a local, so that the type checker narrows it inside the lambda
    for seg in coll.bvp.segments:
        if rb.seeded:
            if seg.guess is None:
                raise ProblemError(
                    f"rebuild: seeded, but segment {seg.name!r} of the new problem has no guess"
                )
            fns.append(lambda sig, g=seg.guess: g(np.asarray(sig), coll.bvp.parameters))
            continue
        if hook is not None:
            fns.append(lambda sig, seg=seg: hook(seg.name, np.asarray(sig), profile))
            continue
        old, a, b = rb.pieces.get(seg.name, (seg.name, 0.0, 1.0))
        if old not in profile.segment_names:
            raise ProblemError(
                f"rebuild: new segment {seg.name!r} is taken from {old!r}, "
                f"which the old solution does not have "
                f"({profile.segment_names})"
            )
        old_states = profile.states(old)
        for st in seg.states:
            if st not in old_states and st not in rb.defaults:
                raise ProblemError(
                    f"rebuild: state {st!r} of new segment {seg.name!r} is not "
                    f"in old segment {old!r} ({old_states}): give it in defaults"
                )

        def fn(sig, seg=seg, old=old, a=a, b=b, old_states=old_states):
            sig = np.asarray(sig, float)
            X = profile.at_sigma(a + (b - a) * sig, old)
            cols = []
            for st in seg.states:
                if st in old_states:
                    cols.append(X[old_states.index(st)])
                else:
                    v = rb.defaults[st]
                    cols.append(
                        np.asarray(v(sig), float) if callable(v) else np.full(sig.shape, float(v))
                    )
            return np.column_stack(cols)

        fns.append(fn)
    free = [float(rb.params.get(f, params.get(f, coll.bvp.parameters[f]))) for f in coll.free]
    return coll.from_function(cont.mesh, fns, free)


class Run:
    """Every branch of one run, across the problems that structure changes lead to.

    Parameters
    ----------
    make_continuer
        ``make_continuer(problem, settings, writer, stats) -> Continuer``: how this run
        discretises a problem (mesh, corrector, compiled evaluation); it must pass ``writer``
        and ``stats`` on, so that files, branch ids, labels and statistics are the run's.
    writer
        Where results go (none: kept in memory only).
    max_rebuilds
        Structure changes allowed in one run (a guard against two events undoing each other).
    """

    def __init__(
        self,
        make_continuer: MakeContinuer,
        writer: ResultWriter | None = None,
        max_rebuilds: int = 50,
    ):
        self.make = make_continuer
        self.writer = writer or ResultWriter(None, {})
        self.stats = Stats()
        self.max_rebuilds = max_rebuilds
        self.transitions: list[dict[str, Any]] = []
        self.continuers: list[tuple[Branch, Continuer]] = []  # every branch and its Continuer

    @property
    def branches(self) -> list[Branch]:
        """Every branch of the run, in the order followed."""
        return [b for b, _ in self.continuers]

    def continuer(self, problem: BVP, settings: Settings) -> Continuer:
        """A Continuer of this run for ``problem``."""
        cont = self.make(problem, settings, self.writer, self.stats)
        if cont.writer is not self.writer or cont.stats is not self.stats:
            raise ValueError("make_continuer must pass the run's writer and stats on")
        return cont

    def follow(
        self, cont: Continuer, start: Point, parent: str | None = None, label_start: bool = True
    ) -> list[Branch]:
        """Follow a branch and, through rebuild events, the branches it leads to (in order)."""
        out = []
        while True:
            br = cont.follow(start, parent=parent, label_start=label_start)
            self.writer.set_branch_info(br, structure=dict(cont.coll.bvp.structure))
            out.append(br)
            self.continuers.append((br, cont))
            stop = br.stop
            if stop is None or stop.kind != "event" or stop.event.action != "rebuild":
                return out
            if len(self.transitions) >= self.max_rebuilds:
                log.warning(
                    "%s: %d structure changes in this run, max_rebuilds reached: the "
                    "branch ends here",
                    stop.label,
                    len(self.transitions),
                )
                return out
            nxt = self._rebuild(cont, br, stop)
            if nxt is None:
                return out
            cont, start = nxt
            parent, label_start = stop.label, False

    def switch(
        self, cont: Continuer, bp: Point, settings: SwitchSettings | None = None
    ) -> list[Branch]:
        """Branch switching at ``bp`` (:meth:`Continuer.switch`), through rebuilds."""
        out: list[Branch] = []

        def follow(start: Point, parent: str | None, label_start: bool) -> Branch:
            branches = self.follow(cont, start, parent, label_start)
            out.extend(branches)
            return branches[0]

        cont.switch(bp, settings=settings, follow=follow)
        return out

    def _rebuild(self, cont: Continuer, br: Branch, stop: Stop) -> tuple[Continuer, Point] | None:
        pt = next(p for p in br.special if p.label == stop.label)
        hook = cont.coll.bvp.rebuild
        if hook is None:
            log.warning(
                "%s asks for a rebuild but problem %r has no rebuild hook: the branch ends here",
                stop.label,
                cont.coll.bvp.name,
            )
            return None
        sol = cont.solution(pt)
        rb = hook(sol, stop)
        if rb is None:
            log.info("%s: the rebuild hook declines; the branch ends here", stop.label)
            return None
        prob = rb.problem
        for name in prob.parameters:
            if name in rb.params:
                prob.parameters[name] = float(rb.params[name])
            elif name in pt.params:
                prob.parameters[name] = pt.params[name]
        if rb.structure is not None:
            prob.structure = dict(rb.structure)
        new = self.continuer(
            prob,
            replace(cont.set, events=[e for e in cont.set.events if e not in cont.coll.bvp.events]),
        )
        u = carry(sol.profile(), pt.params, new, rb)
        direction = float(np.sign(pt.tangent[cont.ipar])) or 1.0
        start = new.start(u, direction=direction)
        moved = max(
            [
                abs(start.params[k] - pt.params[k])
                for k in start.params
                if k in pt.params and k != cont.set.parameter
            ],
            default=0.0,
        )
        record = {
            "at": stop.label,
            "type": pt.type,
            "from_branch": br.id,
            "to_branch": self.writer.next_branch_id(),
            "parameter": cont.set.parameter,
            "value": pt.params[cont.set.parameter],
            "from_structure": dict(cont.coll.bvp.structure),
            "to_structure": dict(prob.structure),
            "start_newton_iterations": start.iterations,
        }
        self.transitions.append(record)
        self.writer.add_transition(record)
        log.info(
            "%s: structure %s -> %s at %s = %.10g (parameters moved by %.2g in the re-convergence)",
            stop.label,
            record["from_structure"],
            record["to_structure"],
            cont.set.parameter,
            record["value"],
            moved,
        )
        return new, start
