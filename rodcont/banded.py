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
from scipy.linalg import lapack

from .linalg import SingularMatrix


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

    def __init__(self, rows: np.ndarray, cols: np.ndarray, r: int, col_block: np.ndarray,
                 max_band: int = 200):
        rows, cols, col_block = (np.asarray(a, np.int64) for a in (rows, cols, col_block))
        nb = int(col_block.max()) + 1
        gcols = np.flatnonzero(col_block < 0)
        npg = len(gcols)
        gindex = np.full(r, -1)
        gindex[gcols] = np.arange(npg)
        # rows: local (touching blocks b, b+1 at most) or global
        blk = col_block[cols]
        lo = np.full(r, nb, np.int64)
        hi = np.full(r, -1, np.int64)
        on_chain = blk >= 0
        np.minimum.at(lo, rows[on_chain], blk[on_chain])
        np.maximum.at(hi, rows[on_chain], blk[on_chain])
        local = (hi >= 0) & (hi - lo <= 1)
        grows = np.flatnonzero(~local)
        ng = len(grows)
        gr_index = np.full(r, -1)
        gr_index[grows] = np.arange(ng)
        # augmented columns, block by block: [its columns, p_b, σ_b]
        sizes = np.bincount(col_block[col_block >= 0], minlength=nb) + npg + ng
        start = np.concatenate([[0], np.cumsum(sizes)])
        N = int(start[-1])
        aug_col = np.full(r, -1, np.int64)
        chain_cols = np.flatnonzero(col_block >= 0)
        order = np.lexsort((chain_cols, col_block[chain_cols]))
        cc = chain_cols[order]
        pos_in_block = np.arange(len(cc)) - np.searchsorted(col_block[cc], col_block[cc])
        aug_col[cc] = start[col_block[cc]] + pos_in_block
        nbc = np.bincount(col_block[col_block >= 0], minlength=nb)

        def pcopy(b, k):
            return start[b] + nbc[b] + k

        def sigma(b, g):
            return start[b] + nbc[b] + npg + g

        aug_col[gcols] = pcopy(nb - 1, np.arange(npg))  # the copy that stands for p
        # augmented rows, block by block: [σ init (b = 0)], local rows of b, p and σ links
        # (b < last), final global rows (last block)
        row_of = np.full(r, -1, np.int64)
        ri = 0
        const_r, const_c, const_v = [], [], []
        lrows = np.flatnonzero(local)
        lrows = lrows[np.argsort(lo[lrows], kind="stable")]
        lstart = np.searchsorted(lo[lrows], np.arange(nb + 1))
        link_row = np.zeros(nb, np.int64)  # first p-link row of each block
        for b in range(nb):
            if b == 0:
                for g in range(ng):
                    const_r.append(ri), const_c.append(sigma(0, g)), const_v.append(1.0)
                    ri += 1
            mine = lrows[lstart[b] : lstart[b + 1]]
            row_of[mine] = ri + np.arange(len(mine))
            ri += len(mine)
            if b < nb - 1:
                link_row[b] = ri
                for k in range(npg):
                    const_r += [ri, ri]
                    const_c += [pcopy(b + 1, k), pcopy(b, k)]
                    const_v += [1.0, -1.0]
                    ri += 1
                for g in range(ng):
                    const_r += [ri, ri]
                    const_c += [sigma(b + 1, g), sigma(b, g)]
                    const_v += [1.0, -1.0]
                    ri += 1
            else:
                row_of[grows] = ri + np.arange(ng)
                for g in range(ng):
                    const_r.append(ri), const_c.append(sigma(b, g)), const_v.append(1.0)
                    ri += 1
        if ri != N:
            raise ValueError(f"augmented system not square: {ri} rows, {N} columns")
        # where every nonzero goes
        is_g = gr_index[rows] >= 0
        vr = np.empty(len(rows), np.int64)
        vc = np.empty(len(rows), np.int64)
        vs = np.ones(len(rows))
        # local rows: own row; global columns on the row's block copy
        lr = ~is_g
        vr[lr] = row_of[rows[lr]]
        gc = gindex[cols] >= 0
        vc[lr & ~gc] = aug_col[cols[lr & ~gc]]
        vc[lr & gc] = pcopy(lo[rows[lr & gc]], gindex[cols[lr & gc]])
        # global rows: entries on block b < last go to the σ-link of b (negated), the rest to
        # the final row
        b_of = np.where(gc, nb - 1, np.maximum(col_block[cols], 0))
        to_link = is_g & (b_of < nb - 1)
        gi = gr_index[rows]
        vr[to_link] = link_row[b_of[to_link]] + npg + gi[to_link]
        vs[to_link] = -1.0
        fin = is_g & ~to_link
        vr[fin] = row_of[rows[fin]]
        vc[is_g & ~gc] = aug_col[cols[is_g & ~gc]]
        vc[is_g & gc] = pcopy(nb - 1, gindex[cols[is_g & gc]])
        allr = np.concatenate([vr, const_r]).astype(np.int64)
        allc = np.concatenate([vc, const_c]).astype(np.int64)
        kl = int(max(0, np.max(allr - allc)))
        ku = int(max(0, np.max(allc - allr)))
        if kl + ku > max_band:
            raise ValueError(f"band too wide ({kl} + {ku})")
        self.kl, self.ku, self.N, self.r = kl, ku, N, r
        ld = 2 * kl + ku + 1
        self._shape = (ld, N)
        flat = allc * ld + (kl + ku + allr - allc)  # Fortran-order index into the band storage
        self._val_idx, self._val_sign = flat[: len(rows)], vs
        self._const_idx, self._const_val = flat[len(rows) :], np.asarray(const_v)
        self.row_of, self.aug_col = row_of, aug_col
        self._iota = np.arange(N, dtype=np.int32)  # unpivoted rows, for the determinant sign
        self._pattern = (rows, cols)
        self._sign: float | None = None

    @property
    def sign(self) -> float:
        """sign det(augmented) · sign det(original), the same for every matrix of the pattern:
        found once, on random values (computed when first needed: it costs a dense LU)."""
        if self._sign is None:
            rows, cols = self._pattern
            vals = np.random.default_rng(0).standard_normal(len(rows))
            dense = np.zeros((self.r, self.r))
            np.add.at(dense, (rows, cols), vals)
            s_ref, _ = np.linalg.slogdet(dense)
            self._sign = 1.0  # factor() and slogdet() below use the raw sign
            s_aug, _ = self.factor(vals).slogdet()
            self._sign = float(s_ref * s_aug) if s_ref != 0 and s_aug != 0 else 1.0
        return self._sign

    @property
    def flops(self) -> float:
        """Rough cost of one factorisation (for choosing between solvers)."""
        return float(self.N * self.kl * (self.kl + self.ku))

    def factor(self, values: np.ndarray) -> BandedLU:
        ab = np.zeros(self._shape, order="F")
        flat = ab.ravel(order="F")
        flat[self._const_idx] = self._const_val
        flat[self._val_idx] = values * self._val_sign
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
        d = self.lu[c.kl + c.ku]
        flips = np.count_nonzero(self.piv != c._iota)
        sign = -1.0 if (flips + np.count_nonzero(d < 0)) % 2 else 1.0
        return sign * c.sign, float(np.sum(np.log(np.abs(d))))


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
        self.chain = BandedChain(np.concatenate([rows, np.full(nc, nr)]),
                                 np.concatenate([jc, np.arange(nc)]), nc, col_block)
        self._vals = np.empty(len(rows) + nc)
        self._nnz = len(rows)

    @property
    def flops(self) -> float:
        return self.chain.flops

    def factor(self, jac_nz: np.ndarray, border: np.ndarray,
               rhs: np.ndarray | None = None) -> BandedLU:
        """Factorise (``rhs`` is solved afterwards by the caller, as for the dense LU)."""
        self._vals[: self._nnz] = jac_nz
        self._vals[self._nnz :] = border
        return self.chain.factor(self._vals)
