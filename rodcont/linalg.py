"""Factorisations of the bordered Newton matrix that also give sign and log|det|.

One factorisation serves the Newton step, the tangent and the branch-point test function.
:func:`~rodcont.solvers.bordered_solver` picks it: a banded LU of the whole matrix
(:mod:`rodcont.banded`) for small interval blocks, the condensation
(:mod:`rodcont.condensation`) for large ones; the dense LAPACK LU and SuperLU here are the
fallbacks for layouts neither handles.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, Protocol, TypeVar

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla
from scipy.linalg import lapack
from threadpoolctl import ThreadpoolController

DENSE_LIMIT = 150


_controller: ThreadpoolController | None = None


def single_threaded_blas():
    """Context in which BLAS/LAPACK use one thread. Every matrix factorised here is small
    (blocks of tens of rows, a Schur complement of a few hundred): OpenBLAS threads add only
    synchronisation (measured in the README's "Linear algebra").

    The libraries are found once (scanning the loaded libraries at every call would cost as
    much as the steps of a small problem); numpy's and scipy's BLAS are loaded by then."""
    global _controller
    if _controller is None:
        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")


_F = TypeVar("_F", bound=Callable[..., Any])


def blas_single_threaded(fn: _F) -> _F:
    """Decorator: ``fn`` runs in :func:`single_threaded_blas` (the public entry points of a
    continuation, so that no factorisation of theirs runs threaded)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with single_threaded_blas():
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


class BorderedSolver(Protocol):
    """What :func:`~rodcont.solvers.bordered_solver` returns: factorises ``[J; border^T]``
    from J's nonzeros (CasADi CSC order); the result solves (``.solve``, ``.presolved`` for
    ``rhs``) and gives ``.slogdet()``."""

    def factor(
        self, jac_nz: np.ndarray, border: np.ndarray, rhs: np.ndarray | None = None
    ) -> Any: ...


class SingularMatrix(ArithmeticError):
    """The bordered matrix is numerically singular."""


def _perm_parity(p: np.ndarray) -> int:
    """+1 for an even permutation, −1 for an odd one: n minus the number of cycles, the
    cycles counted by pointer jumping (each index learns the smallest index on its cycle)."""
    p = np.asarray(p)
    low, jump = np.arange(len(p)), p
    for _ in range(max(1, int(len(p)).bit_length())):
        low = np.minimum(low, low[jump])
        jump = jump[jump]
    cycles = int(np.count_nonzero(low == np.arange(len(p))))
    return -1 if (len(p) - cycles) % 2 else 1


def lu_slogdet(diag: np.ndarray, piv: np.ndarray, iota: np.ndarray) -> tuple[float, float]:
    """Sign and log|det| of a LAPACK LU (``getrf``, ``gbtrf``, ``gesv``): U's diagonal ``diag``
    and the pivots ``piv`` (0-based, as scipy returns them; any shape) against the unpivoted
    rows ``iota``: each row interchange and each negative pivot flips the sign."""
    odd = (np.count_nonzero(piv != iota) + np.count_nonzero(diag < 0)) % 2
    return (-1.0 if odd else 1.0), float(np.log(np.abs(diag)).sum())


class DenseLU:
    presolved = None

    def __init__(self, A: np.ndarray):
        lu, piv, info = lapack.dgetrf(A, overwrite_a=True)
        if info > 0:
            raise SingularMatrix(f"zero pivot at {info}")
        self._lu, self._piv = lu, piv

    def solve(self, b: np.ndarray, transpose: bool = False) -> np.ndarray:
        x, info = lapack.dgetrs(self._lu, self._piv, b, trans=int(transpose))
        return x

    def slogdet(self) -> tuple[float, float]:
        return lu_slogdet(np.diag(self._lu), self._piv, np.arange(len(self._piv)))


class SparseLU:
    presolved = None

    def __init__(self, A: sps.csc_matrix):
        try:
            self._f = spla.splu(A, permc_spec="COLAMD")
        except RuntimeError as e:
            raise SingularMatrix(str(e)) from e

    def solve(self, b: np.ndarray, transpose: bool = False) -> np.ndarray:
        return self._f.solve(b, trans="T" if transpose else "N")

    def slogdet(self) -> tuple[float, float]:
        d = self._f.U.diagonal()
        sign = _perm_parity(self._f.perm_r) * _perm_parity(self._f.perm_c)
        sign *= (-1) ** int(np.count_nonzero(d < 0))
        return float(sign), float(np.sum(np.log(np.abs(d))))


class BorderedMatrix:
    """Assembles ``[J; r^T]`` from CasADi CSC data with the sparsity fixed once per branch."""

    def __init__(self, sparsity: tuple[np.ndarray, np.ndarray, tuple[int, int]]):
        rows, colind, (nr, nc) = sparsity
        if nr != nc - 1:
            raise ValueError(f"Jacobian must be (N-1) x N, got {nr} x {nc}")
        self.n = nc
        self.dense = nc <= DENSE_LIMIT
        # Border row appended as a full row: CSC with the extra row index nr in every column.
        counts = np.diff(colind)
        self._pos_border = colind[1:] + np.arange(1, nc + 1) - 1
        new_colind = np.concatenate([[0], np.cumsum(counts + 1)])
        new_rows = np.empty(new_colind[-1], dtype=np.int32)
        mask = np.ones(new_colind[-1], bool)
        mask[self._pos_border] = False
        new_rows[mask] = rows
        new_rows[self._pos_border] = nr
        self._mask, self._rows, self._colind = mask, new_rows, new_colind
        self._jrows, self._jcols = rows, np.repeat(np.arange(nc), counts)
        self._data = np.empty(new_colind[-1])

    def factor(self, jac_nz: np.ndarray, border: np.ndarray, rhs: np.ndarray | None = None):
        """Factor ``[J; border^T]`` given J's nonzeros in CasADi's CSC order.

        ``rhs`` is accepted for interface compatibility with the condensed solver (which
        solves it during the factorisation); here the caller solves afterwards."""
        if self.dense:
            A = np.zeros((self.n, self.n), order="F")
            A[self._jrows, self._jcols] = jac_nz
            A[-1, :] = border
            return DenseLU(A)
        self._data[self._mask] = jac_nz
        self._data[self._pos_border] = border
        A = sps.csc_matrix((self._data.copy(), self._rows, self._colind), shape=(self.n, self.n))
        return SparseLU(A)
