"""Why a Newton matrix is singular, in the problem's own names.

A free parameter that appears in no equation (a typo'd name in a condition, a reaction force
added as free but never used) gives an identically zero Jacobian column: the Newton matrix is
singular at any point, and no starting guess can help. :func:`vanishing_unknowns` names such
unknowns; :func:`start_hint` turns them into the sentence appended to the start's error.
"""

from __future__ import annotations

import numpy as np

from .collocation import Collocation


def vanishing_unknowns(coll: Collocation, Jnz: np.ndarray, skip: tuple[int, ...] = ()) -> list[str]:
    """Unknowns whose Jacobian column is exactly zero.

    Parameters
    ----------
    coll
        The discretisation.
    Jnz
        Nonzeros of ``F_u`` in the layout of ``coll.jac_sparsity`` (an
        :class:`~rodcont.collocation.Evaluator`'s second output).
    skip
        Column indices not to report (e.g. the continuation parameter, fixed at a start).

    Returns
    -------
    list of str
        ``"free parameter 'Q'"`` per free parameter, ``"state 'x' of segment 's' (k of K
        values)"`` per state of a segment.
    """
    _, colind, (_, ncol) = coll.jac_sparsity
    col = np.repeat(np.arange(ncol), np.diff(colind))
    colmax = np.zeros(ncol)
    np.maximum.at(colmax, col, np.abs(np.asarray(Jnz, float)))
    zero = colmax == 0.0
    zero[list(skip)] = False
    names = []
    for seg, lay in zip(coll.bvp.segments, coll.layout, strict=True):
        for sl in (lay.mesh_slice, lay.stage_slice):  # both stored state-fastest
            block = zero[sl].reshape(-1, lay.n)
            for i, state in enumerate(seg.states):
                k = int(block[:, i].sum())
                if k:
                    names.append(
                        f"state {state!r} of segment {seg.name!r} ({k} of "
                        f"{block.shape[0]} {'mesh' if sl is lay.mesh_slice else 'stage'}"
                        " values)"
                    )
    for k, name in enumerate(coll.free):
        if zero[coll.n_states_total + k]:
            names.append(f"free parameter {name!r}")
    return names


def singular_hint(coll: Collocation, evaluator, u: np.ndarray, skip: tuple[int, ...] = ()) -> str:
    """``"; the Jacobian columns of ... vanish ..."`` for an error message, or ``""``."""
    _, Jnz = evaluator(u)
    names = vanishing_unknowns(coll, Jnz, skip)
    if not names:
        return ""
    return (
        f"; the Jacobian columns of {', '.join(names)} vanish: no equation depends on "
        "them at this point (a free parameter that no condition uses, a state that no "
        "equation reads?)"
    )


def start_hint(cont, u: np.ndarray) -> str:
    """:func:`singular_hint` for a start of a :class:`~rodcont.continuation.Continuer`, whose
    continuation parameter is fixed (its column is not reported)."""
    return singular_hint(cont.coll, cont.ev, u, (cont.ipar,))
