"""Near-null bases of a bordered matrix (the subspace branch-point test's reduction)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Bases(NamedTuple):
    """Near-null bases of a point's bordered matrix M (:func:`nullspace_bases`).

    ``V``, ``U``: right and left bases, paired: ``Vᵀ M⁻¹ U = diag(sigma)``. ``warm_V``,
    ``warm_U`` and ``warm_H``: the bases they were started from and ``Vwᵀ M⁻¹ Uw`` in those
    (the step test's reduced matrix at this point, from the same solve), if known. (The warm
    arrays, not the warm ``Bases``: that would chain every point's bases to the last one.)
    """

    V: np.ndarray
    U: np.ndarray
    sigma: np.ndarray
    warm_V: np.ndarray | None = None
    warm_U: np.ndarray | None = None
    warm_H: np.ndarray | None = None


def nullspace_bases(
    fac, warm: tuple | None, k: int, n: int, rounds: int | None = None, refresh_left: bool = True
) -> Bases:
    """Right and left bases (V, U) of the k smallest singular directions of the bordered
    matrix M: alternating inverse iteration ``U ← orth(M⁻ᵀ V)``, ``V ← orth(M⁻¹ U)``,
    warm-started from the previous point (one round; two from a random start); paired so that
    ``Vᵀ M⁻¹ U`` is diagonal (the point's reduced matrix in its own bases is then
    ``diag(1/σ)``). Warm bases with a left basis ``Uw`` ride along in the last solve: the step
    test's ``Vwᵀ M⁻¹ Uw`` needs no solve of its own. Without ``refresh_left`` the warm left
    basis is kept (one normal solve instead of a transposed and a normal one): the
    continuation refreshes it at every other point, which the close-pair tests pass with
    every fourth.

    The test needs bases near the small singular directions, not converged ones: any fixed
    bases not orthogonal to the null vectors make the reduced eigenvalues pass through zero at
    a branch point, and the pairing keeps them apart."""
    if warm is None:
        V = np.random.default_rng(11).standard_normal((n, k))
    else:
        V = warm[0]
    if rounds is None:
        rounds = 2 if warm is None else 1
    Uw = warm[1] if warm is not None and len(warm) > 1 else None
    warm_H = None
    for r in range(rounds):
        last = r == rounds - 1
        if last and Uw is not None and not refresh_left:
            U = Uw  # keep the warm left basis this time: V alone follows M
        else:
            U, _ = np.linalg.qr(fac.solve(V, transpose=True))
        ride = last and Uw is not None and U is not Uw  # Uw rides along in the same solve
        X = fac.solve(np.hstack([U, Uw]) if ride and Uw is not None else U)
        if last and Uw is not None:
            assert warm is not None  # Uw is warm's
            warm_H = warm[0].T @ X[:, k:] if ride else warm[0].T @ X
        V, H = np.linalg.qr(X[:, :k])  # H = Vᵀ M⁻¹ U
    # pair the two bases (singular vectors of H): Vᵀ M⁻¹ U is then diagonal at this point, so
    # the reduced matrices of the step start diagonal and keep real eigenvalues while they
    # stay near it, even when two of them are close (two close branch points)
    P, sigma, Qt = np.linalg.svd(H)
    return Bases(V @ P, U @ Qt.T, sigma, None if warm is None else warm[0], Uw, warm_H)
