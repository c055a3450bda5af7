"""Banded LU of a bordered chain matrix, the dense rows and columns unfolded into the band.

Collocation matrices (and their condensed Schur complements) are banded along the mesh
except for a few *global* columns (free parameters) and *global* rows (the arclength border,
integral constraints, conditions coupling distant ends). Keller's trick makes the whole
matrix banded without bordering (which is unstable where the matrix is singular: folds and
branch points): every block of the chain gets its own copy p_b of the global unknowns with
p_{b+1} − p_b = 0, and every global row g·x = Σ_b g_b x_b + g_p p is accumulated along the
chain, σ_0 = 0, σ_{b+1} = σ_b + g_b x_b, ending in σ_last + g_last x_last + g_p p = rhs. The
augmented matrix is square, banded, and one LAPACK ``dgbtrf`` (partial pivoting) factorises it:
the original matrix is its Schur complement with respect to unit-triangular auxiliary blocks,
so solves, transposed solves and |det| carry over exactly (det up to a constant sign, fixed
once per pattern).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sps
from scipy.linalg import lapack

from .linalg import SingularMatrix, SparseLU, lu_slogdet


class BandedChain:
    """Pattern analysis of an r × r matrix for :meth:`factor`.

    Parameters
    ----------
    rows, cols
        Coordinates of the nonzeros (the order of the values passed to :meth:`factor`).
    r
        Size of the square matrix.
    col_block
        Chain block of every column (consecutive integers from 0 along the chain), −1 for
        a global column.

    Raises
    ------
    ValueError
        If the band would be too wide to pay off (``max_band``).
    """

    def __init__(
        self, rows: np.ndarray, cols: np.ndarray, r: int, col_block: np.ndarray, max_band: int = 200
    ):
        rows, cols, col_block = (np.asarray(a, np.int64) for a in (rows, cols, col_block))
        self.r = r
        self.nb = int(col_block.max()) + 1
        gcols = np.flatnonzero(col_block < 0)
        self.npg = len(gcols)
        self._gindex = np.full(r, -1)
        self._gindex[gcols] = np.arange(self.npg)
        lo, grows = self._classify_rows(rows, col_block[cols], r)
        self.ng = len(grows)
        self._columns(col_block, gcols)
        const = self._rows(lo, grows)
        vr, vc, vs = self._place(rows, cols, col_block, lo, grows)
        allr = np.concatenate([vr, const[0]])
        allc = np.concatenate([vc, const[1]])
        kl = int(max(0, np.max(allr - allc)))
        ku = int(max(0, np.max(allc - allr)))
        if kl + ku > max_band:
            raise ValueError(f"band too wide ({kl} + {ku})")
        self.kl, self.ku = kl, ku
        ld = 2 * kl + ku + 1
        self._shape = (ld, self.N)
        flat = allc * ld + (kl + ku + allr - allc)  # Fortran-order index into the band storage
        self._val_idx, self._val_sign = flat[: len(rows)], vs
        self._template = np.zeros(self._shape, order="F")
        self._template.ravel(order="F")[flat[len(rows) :]] = const[2]
        self._iota = np.arange(self.N, dtype=np.int32)  # unpivoted rows, for the det sign
        self._pattern = (rows, cols)
        self._sign: float | None = None

    @staticmethod
    def _classify_rows(rows, blk, r) -> tuple[np.ndarray, np.ndarray]:
        """First chain block of every row, and the global rows: those touching blocks farther
        apart than neighbours, or none."""
        nb_big = int(blk.max()) + 2
        lo = np.full(r, nb_big, np.int64)
        hi = np.full(r, -1, np.int64)
        on = blk >= 0
        np.minimum.at(lo, rows[on], blk[on])
        np.maximum.at(hi, rows[on], blk[on])
        local = (hi >= 0) & (hi - lo <= 1)
        return lo, np.flatnonzero(~local)

    def _columns(self, col_block, gcols) -> None:
        """Augmented columns, block by block: σ_b, the block's own columns, p_b. (σ_b first:
        its link row, dense over the block, then sits at the block's top, which keeps the
        lower bandwidth — the pivoting cost — at the width of the local rows.)"""
        nb, npg, ng = self.nb, self.npg, self.ng
        chain = np.flatnonzero(col_block >= 0)
        self._nbc = nbc = np.bincount(col_block[chain], minlength=nb)
        self._start = start = np.concatenate([[0], np.cumsum(nbc + npg + ng)])
        self.N = int(start[-1])
        cc = chain[np.lexsort((chain, col_block[chain]))]  # by block, then column
        pos = np.arange(len(cc)) - np.searchsorted(col_block[cc], col_block[cc])
        self.aug_col = np.full(self.r, -1, np.int64)
        self.aug_col[cc] = start[col_block[cc]] + ng + pos
        self.aug_col[gcols] = self._pcopy(nb - 1, np.arange(npg))  # the copy standing for p

    def _pcopy(self, b, k):
        return self._start[b] + self.ng + self._nbc[b] + k

    def _sigma(self, b, g):
        return self._start[b] + g

    def _rows(self, lo, grows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Augmented rows, block by block: [σ_0 = 0 (first block)], the links
        σ_{b+1} − σ_b − g_b·x_b, the block's local rows, the links p_{b+1} − p_b (links in all
        but the last block), the global rows' final equations (last block). Returns the
        constant ±1 entries."""
        nb, npg, ng = self.nb, self.npg, self.ng
        self.row_of = np.full(self.r, -1, np.int64)
        self._sigma_link_row = np.zeros(nb, np.int64)  # first σ-link row of each block
        lrows = np.setdiff1d(np.arange(self.r), grows, assume_unique=True)
        lrows = lrows[np.argsort(lo[lrows], kind="stable")]
        lstart = np.searchsorted(lo[lrows], np.arange(nb + 1))
        cr, cc, cv = [], [], []

        def link(row, col, b, k):  # col(b + 1, k) − col(b, k)
            cr.extend((row, row)), cc.extend((col(b + 1, k), col(b, k))), cv.extend((1.0, -1.0))

        ri = 0
        for g in range(ng):
            cr.append(ri)
            cc.append(self._sigma(0, g))
            cv.append(1.0)
            ri += 1
        for b in range(nb):
            last = b == nb - 1
            if not last:
                self._sigma_link_row[b] = ri
                for g in range(ng):
                    link(ri, self._sigma, b, g)
                    ri += 1
            mine = lrows[lstart[b] : lstart[b + 1]]
            self.row_of[mine] = ri + np.arange(len(mine))
            ri += len(mine)
            if last:
                break
            for k in range(npg):
                link(ri, self._pcopy, b, k)
                ri += 1
        self.row_of[grows] = ri + np.arange(ng)
        for g in range(ng):
            cr.append(ri)
            cc.append(self._sigma(nb - 1, g))
            cv.append(1.0)
            ri += 1
        if ri != self.N:
            raise ValueError(f"augmented system not square: {ri} rows, {self.N} columns")
        return (np.asarray(cr, np.int64), np.asarray(cc, np.int64), np.asarray(cv, float))

    def _place(self, rows, cols, col_block, lo, grows):
        """Augmented (row, column, sign) of every nonzero: a local row keeps its row, with its
        global columns on its block's parameter copy; a global row's entries on block b < last
        go (negated) to the σ-link of b, the others to its final equation."""
        nb = self.nb
        gr_index = np.full(self.r, -1)
        gr_index[grows] = np.arange(self.ng)
        gc = self._gindex[cols] >= 0
        is_g = gr_index[rows] >= 0
        b_of = np.where(gc, np.where(is_g, nb - 1, lo[rows]), col_block[cols])
        vr = self.row_of[rows].copy()
        to_link = is_g & (b_of < nb - 1)
        vr[to_link] = self._sigma_link_row[b_of[to_link]] + gr_index[rows[to_link]]
        vc = np.where(
            gc, self._pcopy(np.minimum(b_of, nb - 1), self._gindex[cols]), self.aug_col[cols]
        )
        vs = np.where(to_link, -1.0, 1.0)
        return vr, vc, vs

    @property
    def sign(self) -> float:
        """sign det(augmented) · sign det(original), the same for every matrix of the pattern:
        found once, on random values (by a sparse LU; the solvers chosen for a run fix it when
        they are set up, see :func:`~rodcont.solvers.bordered_solver`)."""
        if self._sign is None:
            rows, cols = self._pattern
            vals = np.random.default_rng(0).standard_normal(len(rows))
            ref = sps.csc_matrix((vals, (rows, cols)), shape=(self.r, self.r))  # sums repeats
            s_ref, _ = SparseLU(ref).slogdet()
            self._sign = 1.0  # factor() and slogdet() below use the raw sign
            s_aug, _ = self.factor(vals).slogdet()
            self._sign = float(s_ref * s_aug) if s_ref != 0 and s_aug != 0 else 1.0
        return self._sign

    @property
    def flops(self) -> float:
        """Rough cost of one factorisation (for choosing between solvers)."""
        return float(self.N * self.kl * (self.kl + self.ku))

    def factor(self, values: np.ndarray) -> BandedLU:
        ab = self._template.copy(order="F")  # the constant ±1 entries already in place
        ab.ravel(order="F")[self._val_idx] = values * self._val_sign
        lu, piv, info = lapack.dgbtrf(ab, self.kl, self.ku, overwrite_ab=1)
        if info > 0:
            raise SingularMatrix(f"zero pivot {info} in the banded LU")
        return BandedLU(self, lu, piv)


class BandedLU:
    """A factorised :class:`BandedChain` matrix: solves of the original system and its
    transpose (one right-hand side or a matrix of them), sign and log|det|."""

    presolved = None

    def __init__(self, chain: BandedChain, lu: np.ndarray, piv: np.ndarray):
        self.c, self.lu, self.piv = chain, lu, piv

    def solve(self, b: np.ndarray, transpose: bool = False) -> np.ndarray:
        c = self.c
        into, out = (c.aug_col, c.row_of) if transpose else (c.row_of, c.aug_col)
        rhs = np.zeros((c.N, *b.shape[1:]))
        rhs[into] = b
        x, info = lapack.dgbtrs(self.lu, c.kl, c.ku, rhs, self.piv, trans=int(transpose))
        return x[out]

    def slogdet(self) -> tuple[float, float]:
        c = self.c
        sign, logdet = lu_slogdet(self.lu[c.kl + c.ku], self.piv, c._iota)  # U's diagonal
        return sign * c.sign, logdet


class BandedBordered:
    """Factorises ``[J; border^T]`` as one :class:`BandedChain` (same interface as
    :class:`~rodcont.linalg.BorderedMatrix`): for problems whose interval blocks are small
    (a few states), cheaper than both a dense LU and the condensation.

    Parameters
    ----------
    sparsity
        ``(rows, colind, shape)`` of the (N−1) × N Jacobian in CasADi's CSC order.
    col_block
        :meth:`~rodcont.collocation.Collocation.chain_blocks`.
    """

    def __init__(self, sparsity, col_block: np.ndarray):
        rows, colind, (nr, nc) = sparsity
        jc = np.repeat(np.arange(nc), np.diff(colind))
        self.chain = BandedChain(
            np.concatenate([rows, np.full(nc, nr)]),
            np.concatenate([jc, np.arange(nc)]),
            nc,
            col_block,
        )
        self._vals = np.empty(len(rows) + nc)
        self._nnz = len(rows)

    @property
    def flops(self) -> float:
        return self.chain.flops

    def factor(
        self, jac_nz: np.ndarray, border: np.ndarray, rhs: np.ndarray | None = None
    ) -> BandedLU:
        """Factorise (``rhs`` is solved afterwards by the caller, as for the dense LU)."""
        self._vals[: self._nnz] = jac_nz
        self._vals[self._nnz :] = border
        return self.chain.factor(self._vals)
