"""A computed solution as seen by monitors and users: states by name, at any σ."""

from __future__ import annotations

from collections.abc import Callable
from weakref import WeakKeyDictionary

import numpy as np

from .collocation import Collocation
from .profiles import Profile, profile_of

_SAMPLE_BASIS: WeakKeyDictionary[Collocation, dict[int, np.ndarray]] = WeakKeyDictionary()
"""Basis values at the equispaced sample points, per discretisation and points per interval."""


class Solution:
    """One point of a branch: the unknown vector on its mesh, with named access.

    Parameters
    ----------
    coll
        The discretisation the vector belongs to.
    u
        Unknown vector (states at mesh and stage nodes, then free parameters).
    p_fixed
        Values of all parameters (free entries are taken from ``u``).
    mesh
        The σ-mesh of every segment, stacked.
    params
        All parameter values, if already known (else taken from ``u`` and ``p_fixed``).
    """

    def __init__(
        self,
        coll: Collocation,
        u: np.ndarray,
        p_fixed: np.ndarray,
        mesh: np.ndarray,
        params: dict[str, float] | None = None,
    ):
        self.coll, self.u, self.mesh = coll, np.asarray(u), np.asarray(mesh)
        self.p_fixed = np.asarray(p_fixed)
        self.params = coll.all_params(self.u, self.p_fixed) if params is None else params
        self._segnames = [s.name for s in coll.bvp.segments]
        # what monitors derive from this solution and share (e.g. the rod's nodal fields),
        # keyed by the deriving module: computed once per point, not once per monitor
        self.cache: dict[str, object] = {}

    def profile(self) -> Profile:
        """The states as a callable of arc length, per segment
        (:class:`~rodcont.profiles.Profile`, as ``solve_bvp``'s ``sol.sol``)."""
        return profile_of(self.coll, self.u, self.mesh, self.params)

    # -- lookup ----------------------------------------------------------------------------
    def _seg(self, state: str, segment: str | None) -> tuple[int, int]:
        if segment is None:
            hits = [i for i, s in enumerate(self.coll.bvp.segments) if state in s.states]
            if not hits:
                known = sorted({x for s in self.coll.bvp.segments for x in s.states})
                raise KeyError(f"no state {state!r}; states: {known}")
            if len(hits) > 1:
                raise KeyError(
                    f"state {state!r} is in segments "
                    f"{[self._segnames[i] for i in hits]}; name the segment"
                )
            si = hits[0]
        else:
            if segment not in self._segnames:
                raise KeyError(f"no segment {segment!r}; segments: {self._segnames}")
            si = self._segnames.index(segment)
            if state not in self.coll.bvp.segments[si].states:
                raise KeyError(
                    f"segment {segment!r} has no state {state!r} (has "
                    f"{self.coll.bvp.segments[si].states})"
                )
        return si, self.coll.bvp.segments[si].states.index(state)

    def length(self, segment: str | None = None) -> float:
        """Length scale ℓ of a segment (evaluated at this point's parameters)."""
        seg = self.coll.bvp.segments[0 if segment is None else self._segnames.index(segment)]
        if callable(seg.length):
            return float(seg.length(self.params))
        return float(seg.length)

    def start(self, state: str, segment: str | None = None) -> float:
        si, k = self._seg(state, segment)
        return float(self.coll.unpack(self.u, si)[0][0, k])

    def end(self, state: str, segment: str | None = None) -> float:
        si, k = self._seg(state, segment)
        return float(self.coll.unpack(self.u, si)[0][-1, k])

    def at(self, sigma: float, state: str, segment: str | None = None) -> float:
        si, k = self._seg(state, segment)
        return float(self.coll.evaluate(self.u, self.mesh, si, [sigma])[0, k])

    def nodes(self, state: str, segment: str | None = None) -> np.ndarray:
        """Values at all mesh and stage nodes, in σ order; without ``segment``, of every
        segment that has the state, concatenated in segment order."""
        if segment is None:
            segs = [s.name for s in self.coll.bvp.segments if state in s.states]
            if len(segs) == 1:
                return self.nodes(state, segs[0])
            return np.concatenate([self.nodes(state, s) for s in segs])
        si, k = self._seg(state, segment)
        return self.u[self.coll.node_positions(si, k)]

    def sample_segment(self, si: int, per_interval: int | None = None):
        """(σ, states) at mesh + stage nodes, or ``per_interval`` equispaced points."""
        sg = self.coll.segment_mesh(self.mesh, si)
        if per_interval is None:
            st = self.coll.stage_sigma(sg)
            sig = np.concatenate([np.column_stack([sg[:-1], st]).ravel(), sg[-1:]])
        else:
            t = np.arange(per_interval) * (1.0 / per_interval)  # linspace(0, 1, n, False)
            sig = np.concatenate([(sg[:-1, None] + np.diff(sg)[:, None] * t).ravel(), [1.0]])
            return sig, self._sample_equispaced(si, per_interval)
        return sig, self.coll.evaluate(self.u, self.mesh, si, sig)

    def _sample_equispaced(self, si: int, per_interval: int) -> np.ndarray:
        """:meth:`Collocation.evaluate` at ``per_interval`` equispaced points of every interval
        and at σ = 1: the points sit at the same τ in every interval, so one basis matrix
        (cached per discretisation) serves all and no interval search is needed."""
        xm, Xs = self.coll.unpack(self.u, si)
        return self.sample_coefficients(
            np.concatenate([xm[:-1, None, :], Xs], axis=1), per_interval
        )

    def sample_coefficients(self, P: np.ndarray, per_interval: int) -> np.ndarray:
        """Values at ``per_interval`` equispaced points of every interval and at σ = 1 of the
        piecewise polynomials with interval values ``P`` (NTST, m + 1, k) at τ = (0, c_1 … c_m),
        the representation of the states (used for quantities recovered from them)."""
        cache = _SAMPLE_BASIS.setdefault(self.coll, {})
        if per_interval not in cache:
            tau = np.append(np.arange(per_interval) * (1.0 / per_interval), 1.0)
            cache[per_interval] = self.coll.basis.values(tau)
        L = cache[per_interval]
        return np.concatenate([(L[:-1] @ P).reshape(-1, P.shape[2]), L[-1:] @ P[-1]])

    def integral(self, fn: Callable, segment: str | None = None) -> float:
        """``Σ ∫ fn(s, x, p) ds`` over the segment(s) by the collocation's Gauss quadrature;
        ``x`` maps state names to arrays of stage values, ``s`` is physical arc length."""
        total = 0.0
        for si, seg in enumerate(self.coll.bvp.segments):
            if segment is not None and seg.name != segment:
                continue
            sg = self.coll.segment_mesh(self.mesh, si)
            _, Xs = self.coll.unpack(self.u, si)
            ell = self.length(seg.name)
            x = {nm: Xs[:, :, i] for i, nm in enumerate(seg.states)}
            s = ell * self.coll.stage_sigma(sg)
            w = np.diff(sg)[:, None] * self.coll.basis.b[None, :]
            total += ell * float(np.sum(w * np.asarray(fn(s, x, self.params))))
        return total
