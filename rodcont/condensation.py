"""Condensation of the collocation unknowns (as in AUTO-07p): interval-by-interval elimination.

The bordered Newton matrix, rows and columns regrouped, is::

        stage cols X   mesh values + parameters R
      ┌──────────────┬─────────────────────────┐
    C │ A (block     │ B  (x_j and p columns   │   collocation rows of interval j
      │   diagonal)  │     of each block only) │
      ├──────────────┼─────────────────────────┤
    O │ E            │ G                       │   continuity, conditions, integrals, border
      └──────────────┴─────────────────────────┘

A has one small dense block (n·m × n·m) per interval (blocks of one size form a group: segments
with different numbers of states give several groups, each handled as one batch): each is
LU-factorised once (numpy's
batched LAPACK for small blocks, a loop of LAPACK calls keeping the factors for larger ones),
K = A⁻¹B is formed block by block, and only the Schur complement
S = G − E K (the size of the mesh values plus parameters, block-bidiagonal plus borders) is
factorised. One factorisation gives the Newton step, the tangent and sign / log|det| =
det A · det S (times the constant sign of the regrouping permutation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps
from scipy.linalg import lapack

from .banded import BandedChain, BandedLU
from .linalg import DenseLU, SingularMatrix, SparseLU, _perm_parity, lu_slogdet

SCHUR_DENSE_LIMIT = 300
BATCHED_BLOCK_LIMIT = 16  # rows of an interval block up to which numpy's batched solve wins
_gesv, _getrs = lapack.dgesv, lapack.dgetrs


@dataclass
class _Group:
    """The interval blocks of one size ``q`` (``nb`` of them), with their index maps: rows
    ``C_rows`` and columns ``I_cols`` (block-major), the R columns each block's B touches
    (``B_cols``, padded to ``L``), the O rows touching its columns (``E_rows``, padded to
    ``Rm``), and where its A | [B g] | E parts sit in the factorisation's buffer."""

    q: int
    nb: int
    C_rows: np.ndarray
    I_cols: np.ndarray
    B_cols: np.ndarray
    L: int
    E_rows: np.ndarray
    Rm: int
    E_scatter: sps.csr_array
    B_scatter: sps.csr_array
    split: tuple[int, int, int, int]  # buffer offsets: A, [B g], E, end


class CondensedBordered:
    """Factorises ``[J; border^T]`` by condensation; same interface as ``BorderedMatrix``.

    Parameters
    ----------
    sparsity
        ``(rows, colind, shape)`` of the (N−1) × N Jacobian in CasADi's CSC order.
    blocks
        For every mesh interval of every segment: ``(row0, col0, size)`` — its collocation rows
        ``row0 … row0+size`` and stage unknowns ``col0 … col0+size``. Blocks of different
        sizes (segments with different numbers of states) are grouped by size, each group
        factorised as one batch.
    chain
        Chain block of every unknown (:meth:`~rodcont.collocation.Collocation.chain_blocks`):
        the Schur complement is then factorised by a banded LU (:mod:`rodcont.banded`).
    """

    def __init__(
        self, sparsity, blocks: list[tuple[int, int, int]], chain: np.ndarray | None = None
    ):
        rows, colind, (nr, nc) = sparsity
        rows, colind = np.asarray(rows), np.asarray(colind)
        self.n = nc
        if not blocks:
            raise ValueError("condensation needs at least one interval block")
        sizes = list(dict.fromkeys(b[2] for b in blocks))  # in order of first appearance
        group_of = np.array([sizes.index(b[2]) for b in blocks])
        local_of = np.zeros(len(blocks), int)  # block's index within its group
        for g in range(len(sizes)):
            in_group = np.flatnonzero(group_of == g)
            local_of[in_group] = np.arange(len(in_group))
        row_block = np.full(nc, -1)  # row index (incl. the border row nr) -> block
        col_block = np.full(nc, -1)
        row_pos = np.zeros(nc, int)
        col_pos = np.zeros(nc, int)
        for b, (r0, c0, q) in enumerate(blocks):
            row_block[r0 : r0 + q], row_pos[r0 : r0 + q] = b, np.arange(q)
            col_block[c0 : c0 + q], col_pos[c0 : c0 + q] = b, np.arange(q)
        self.O_rows = np.flatnonzero(row_block < 0)  # includes the border row nr
        self.R_cols = np.flatnonzero(col_block < 0)
        r = len(self.R_cols)
        if len(self.O_rows) != r:
            raise ValueError(f"condensed system not square: {len(self.O_rows)} x {r}")
        self.r = r
        o_index = np.full(nc, -1)
        o_index[self.O_rows] = np.arange(r)
        r_index = np.full(nc, -1)
        r_index[self.R_cols] = np.arange(r)

        jr = rows
        jc = np.repeat(np.arange(nc), np.diff(colind))
        # border row: a full row nr over every column, appended after J's nonzeros
        all_r = np.concatenate([jr, np.full(nc, nr)])
        all_c = np.concatenate([jc, np.arange(nc)])
        self.nnz_j = len(jr)
        rb, cb = row_block[all_r], col_block[all_c]
        kinds = {
            "A": (rb >= 0) & (cb >= 0),
            "B": (rb >= 0) & (cb < 0),
            "E": (rb < 0) & (cb >= 0),
            "G": (rb < 0) & (cb < 0),
        }
        if np.any(kinds["A"] & (rb != cb)):
            raise ValueError("collocation rows couple stage unknowns of different intervals")
        gr, gc = group_of[np.maximum(rb, 0)], group_of[np.maximum(cb, 0)]
        lr, lc = local_of[np.maximum(rb, 0)], local_of[np.maximum(cb, 0)]
        self.groups: list[_Group] = []
        srcs, dsts, g_dsts, ek_flats = [], [], [], []
        off = 0
        for g, q in enumerate(sizes):
            members = [blocks[b] for b in np.flatnonzero(group_of == g)]
            nb = len(members)
            # A: (nb, q, q), each block stored transposed (column-major), which is LAPACK's
            # layout: the blocks are factorised in place, without copies
            k = np.flatnonzero(kinds["A"] & (gr == g))
            a_src, a_dst = k, (lr[k] * q + col_pos[all_c[k]]) * q + row_pos[all_r[k]]
            # B: per block, the R columns it touches (padded to L)
            k = np.flatnonzero(kinds["B"] & (gr == g))
            B_cols, local = _padded_sets(lr[k], r_index[all_c[k]], nb, r)
            L = B_cols.shape[1]
            # [B g] column-major per block like A (its right-hand sides solved in place)
            b_src = k
            bg_dst = (lr[k] * (L + 1) + local[lr[k], r_index[all_c[k]]]) * q + row_pos[all_r[k]]
            # E: per block, the O rows touching it (padded to Rm)
            k = np.flatnonzero(kinds["E"] & (gc == g))
            E_rows, local_r = _padded_sets(lc[k], o_index[all_r[k]], nb, r)
            Rm = E_rows.shape[1]
            e_src = k
            e_dst = (lc[k] * Rm + local_r[lc[k], o_index[all_r[k]]]) * q + col_pos[all_c[k]]
            nA, nBG, nE = nb * q * q, nb * q * (L + 1), nb * Rm * q
            split = (off, off + nA, off + nA + nBG, off + nA + nBG + nE)
            srcs += [a_src, b_src, e_src]
            dsts += [off + a_dst, split[1] + bg_dst, split[2] + e_dst]
            i = np.arange(nb * q)
            g_dsts.append(split[1] + ((i // q) * (L + 1) + L) * q + i % q)
            ek_flats.append((E_rows[:, :, None] + r * B_cols[:, None, :]).ravel())
            self.groups.append(
                _Group(
                    q,
                    nb,
                    np.concatenate([np.arange(r0, r0 + q) for r0, _, _ in members]),
                    np.concatenate([np.arange(c0, c0 + q) for _, c0, _ in members]),
                    B_cols,
                    L,
                    E_rows,
                    Rm,
                    _scatter_matrix(E_rows, r),
                    _scatter_matrix(B_cols, r),
                    split,
                )
            )
            off = split[3]
        self.C_rows = np.concatenate([gp.C_rows for gp in self.groups])
        self.I_cols = np.concatenate([gp.I_cols for gp in self.groups])
        perm_rows = np.concatenate([self.C_rows, self.O_rows])
        perm_cols = np.concatenate([self.I_cols, self.R_cols])
        self.perm_sign = _perm_parity(perm_rows) * _perm_parity(perm_cols)
        # G and the E K scatter: positions in the fixed sparsity of the Schur complement S
        # (G's pattern ∪ the E K pattern), numbered in CSC order, which is also the order of
        # a Fortran-ordered dense S
        k = np.flatnonzero(kinds["G"])
        g_flat = o_index[all_r[k]] + r * r_index[all_c[k]]  # column-major
        ek_flat = np.concatenate(ek_flats)
        self._S_flat = np.unique(np.concatenate([g_flat, ek_flat]))
        g_src, g_dst = k, np.searchsorted(self._S_flat, g_flat)
        self.S_dst = np.searchsorted(self._S_flat, ek_flat)  # per group (nb, Rm, L) raveled
        nS = len(self._S_flat)
        self._vals = np.empty(len(all_r))
        # one buffer holding A | [B g] | E of every group, then G, filled by a single scatter
        # per factorisation
        self._src = np.concatenate([*srcs, g_src])
        self._dst = np.concatenate([*dsts, off + g_dst])
        self._G_start, self._size = off, off + nS
        self._g_dst = np.concatenate(g_dsts)
        rows_s, cols_s = self._S_flat % r, self._S_flat // r
        self._S_csc = sps.csc_matrix(
            (
                np.zeros(nS),
                rows_s.astype(np.int32),
                np.concatenate([[0], np.cumsum(np.bincount(cols_s, minlength=r))]),
            ),
            shape=(r, r),
        )
        self._S_csc.has_canonical_format = True  # sorted, no duplicates by construction
        self._S_band = None
        if chain is not None:
            ids = chain[self.R_cols]
            cb = np.full(r, -1)
            cb[ids >= 0] = np.unique(ids[ids >= 0], return_inverse=True)[1]  # nodes 0, 1, …
            try:
                self._S_band = BandedChain(rows_s, cols_s, r, cb)
                self._S_band.sign  # noqa: B018 -- a constant of the pattern: fixed at set-up
            except ValueError:  # band too wide: dense or sparse LU
                pass

    def factor(
        self, jac_nz: np.ndarray, border: np.ndarray, rhs: np.ndarray | None = None
    ) -> CondensedLU:
        """Factorise; with ``rhs``, its solution is formed in the same batched block solve
        (``.presolved``), which is how the Newton corrector calls it."""
        v = self._vals
        v[: self.nnz_j] = jac_nz
        v[self.nnz_j :] = border
        r = self.r
        buf = np.zeros(self._size)
        buf[self._dst] = v[self._src]
        if rhs is not None:
            buf[self._g_dst] = rhs[self.C_rows]
        facs, Ks, Es, EKs, zs = [], [], [], [], []
        for gp in self.groups:
            nb, q, L, Rm = gp.nb, gp.q, gp.L, gp.Rm
            i0, i1, i2, i3 = gp.split
            A = buf[i0:i1].reshape(nb, q, q).swapaxes(1, 2)  # A[b]: a Fortran-ordered view
            BG = buf[i1:i2].reshape(nb, L + 1, q).swapaxes(1, 2)
            E = buf[i2:i3].reshape(nb, Rm, q)
            # K = A⁻¹B and z = A⁻¹g_C in one solve
            blocks: BatchedBlocks | LapackBlocks
            if q <= BATCHED_BLOCK_LIMIT:
                blocks = BatchedBlocks(A)
                KZ = blocks.solve(BG)
            else:
                blocks, KZ = LapackBlocks(A, BG), BG  # solved in place
            K = KZ[:, :, :L]
            facs.append(blocks)
            Ks.append(K)
            Es.append(E)
            EKs.append((E @ K).ravel())  # (nb, Rm, L)
            zs.append(KZ[:, :, L])
        G = buf[self._G_start :]
        EK = EKs[0] if len(EKs) == 1 else np.concatenate(EKs)
        S = G - np.bincount(self.S_dst, weights=EK, minlength=len(G))
        fS: BandedLU | DenseLU | SparseLU
        if self._S_band is not None:
            fS = self._S_band.factor(S)
        elif r <= SCHUR_DENSE_LIMIT:
            dense = np.zeros((r, r), order="F")
            dense.ravel(order="F")[self._S_flat] = S
            fS = DenseLU(dense)
        else:
            # one CSC object per sparsity, its values overwritten (SuperLU copies them)
            self._S_csc.data[:] = S
            fS = SparseLU(self._S_csc)
        f = CondensedLU(self, facs, Ks, Es, fS)
        if rhs is not None:
            f.presolved = f._finish(rhs, zs)
        return f


class LapackBlocks:
    """The interval blocks A_j, each LU-factorised once by LAPACK (for blocks of ~20 rows and
    more: a loop of LAPACK calls beats numpy's batched solvers there, and det A_j is free).

    ``A`` (and ``rhs``) must hold Fortran-ordered blocks (``A[b].flags.f_contiguous``): they
    are overwritten in place by the LU factors (and by A_j⁻¹ rhs_j, one ``dgesv`` per block).
    """

    def __init__(self, A: np.ndarray, rhs: np.ndarray):
        nb, q, _ = A.shape
        self.LU = A
        self.piv = np.empty((nb, q), np.int32)
        for b in range(nb):
            _, self.piv[b], _, info = _gesv(A[b], rhs[b], overwrite_a=1, overwrite_b=1)
            if info > 0:
                raise SingularMatrix(f"singular collocation block {b} (zero pivot {info})")

    def solve(self, g: np.ndarray, transpose: bool = False) -> np.ndarray:
        """A_j⁻¹ g_j (or A_j⁻ᵀ g_j) for every interval; g of shape (nb, q[, k])."""
        out = np.empty_like(g)
        for b in range(len(self.LU)):
            out[b] = _getrs(self.LU[b], self.piv[b], g[b], trans=int(transpose))[0]
        return out

    def slogdet(self) -> tuple[float, float]:
        return lu_slogdet(
            np.diagonal(self.LU, axis1=1, axis2=2),
            self.piv,
            np.arange(self.LU.shape[1], dtype=np.int32),
        )


class BatchedBlocks:
    """Small interval blocks, solved by numpy's batched LAPACK calls (whose per-matrix cost
    is lowest for blocks of a few rows); det A_j only when asked."""

    def __init__(self, A: np.ndarray):
        self.A = A

    def solve(self, g: np.ndarray, transpose: bool = False) -> np.ndarray:
        A = np.swapaxes(self.A, 1, 2) if transpose else self.A
        try:
            return np.linalg.solve(A, g if g.ndim == 3 else g[:, :, None]).reshape(g.shape)
        except np.linalg.LinAlgError as e:
            raise SingularMatrix(f"singular collocation block ({e})") from None

    def slogdet(self) -> tuple[float, float]:
        sa, la = np.linalg.slogdet(self.A)
        return float(np.prod(sa)), float(np.sum(la))


class CondensedLU:
    """The factorised condensed system: per group of blocks of one size, the factorised
    interval blocks, K = A⁻¹B and E; the factorised Schur complement. ``solve`` takes one
    right-hand side or a matrix of them."""

    def __init__(
        self, st: CondensedBordered, blocks: list, K: list[np.ndarray], E: list[np.ndarray], fS
    ):
        self.st, self.blocks, self.K, self.E, self.fS = st, blocks, K, E, fS
        self.presolved: np.ndarray | None = None

    def solve(self, b: np.ndarray, transpose: bool = False) -> np.ndarray:
        if transpose:
            return self._solve_transposed(b)
        st = self.st
        gCs = [b[gp.C_rows].reshape(gp.nb, gp.q, *b.shape[1:]) for gp in st.groups]
        if not any(np.any(gC) for gC in gCs):  # e.g. the tangent's: only the border row
            return self._finish(b, None)
        return self._finish(b, [f.solve(gC) for f, gC in zip(self.blocks, gCs, strict=True)])

    def _finish(self, b: np.ndarray, z: list[np.ndarray] | None) -> np.ndarray:
        """The rest of a solve from z = A⁻¹ b_C per group (None: b_C = 0)."""
        st = self.st
        rhs = b[st.O_rows]
        if z is not None:
            for gp, E, zg in zip(st.groups, self.E, z, strict=True):
                rhs = rhs - _scatter_add(gp.E_rows, _bmv(E, zg), st.r, gp.E_scatter)
        yR = self.fS.solve(rhs)
        y = np.empty((st.n, *b.shape[1:]))
        y[st.R_cols] = yR
        for g, (gp, K) in enumerate(zip(st.groups, self.K, strict=True)):
            yI = -_bmv(K, yR[gp.B_cols])
            if z is not None:
                yI += z[g]
            y[gp.I_cols] = yI.reshape(gp.nb * gp.q, *b.shape[1:])
        return y

    def slogdet(self) -> tuple[float, float]:
        """det = perm sign · Π det A_j · det S."""
        s, l = self.fS.slogdet()
        s *= self.st.perm_sign
        for f in self.blocks:
            sa, la = f.slogdet()
            s, l = s * sa, l + la
        return float(s), float(l)

    def _solve_transposed(self, g: np.ndarray) -> np.ndarray:
        """``M^T y = g``: [Aᵀ Eᵀ; Bᵀ Gᵀ] [y_C; y_O] = [g_I; g_R] with the same blocks,
        Sᵀ y_O = g_R − Kᵀ g_I, then y_C = A⁻ᵀ (g_I − Eᵀ y_O)."""
        st = self.st
        gIs = [g[gp.I_cols].reshape(gp.nb, gp.q, *g.shape[1:]) for gp in st.groups]
        rhs = g[st.R_cols]
        for gp, K, gI in zip(st.groups, self.K, gIs, strict=True):
            KTg = _bmv(np.swapaxes(K, 1, 2), gI)
            rhs = rhs - _scatter_add(gp.B_cols, KTg, st.r, gp.B_scatter)
        yO = self.fS.solve(rhs, transpose=True)
        y = np.empty((st.n, *g.shape[1:]))
        y[st.O_rows] = yO
        for gp, f, E, gI in zip(st.groups, self.blocks, self.E, gIs, strict=True):
            w = gI - _bmv(np.swapaxes(E, 1, 2), yO[gp.E_rows])
            y[gp.C_rows] = f.solve(w, transpose=True).reshape(gp.nb * gp.q, *g.shape[1:])
        return y


def _bmv(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``M[b] @ x[b]`` for every block b, x of shape (nb, q) or (nb, q, k) (batched BLAS: an
    einsum with an ellipsis is ~15× slower for several right-hand sides)."""
    return (M @ x[:, :, None])[:, :, 0] if x.ndim == 2 else M @ x


def _scatter_add(
    index: np.ndarray, values: np.ndarray, r: int, matrix: sps.csr_array
) -> np.ndarray:
    """``out[index[b, i]] += values[b, i(, k)]`` over all b, i (one or k right-hand sides;
    several by the precomputed 0/1 ``matrix`` of :func:`_scatter_matrix`: ``np.add.at`` costs
    three times as much)."""
    if values.ndim == 2:
        return np.bincount(index.ravel(), weights=values.ravel(), minlength=r)
    return matrix @ values.reshape(-1, values.shape[2])


def _scatter_matrix(index: np.ndarray, r: int) -> sps.csr_array:
    """The (r × index.size) 0/1 matrix of :func:`_scatter_add`."""
    n = index.size
    return sps.csr_array((np.ones(n), (index.ravel(), np.arange(n))), shape=(r, n))


def _padded_sets(
    block: np.ndarray, index: np.ndarray, nb: int, r: int
) -> tuple[np.ndarray, np.ndarray]:
    """For each block, the sorted distinct indices (in 0..r) it touches, padded with 0 to one
    width (padding pairs with zero entries, so it contributes nothing), and the map
    ``local[block, index]`` to the position within that list."""
    sets = [np.unique(index[block == b]) for b in range(nb)]
    width = max(1, max(len(x) for x in sets))
    table = np.zeros((nb, width), int)
    local = np.full((nb, r), -1)
    for b, x in enumerate(sets):
        table[b, : len(x)] = x
        local[b, x] = np.arange(len(x))
    return table, local


def collocation_blocks(coll) -> list[tuple[int, int, int]]:
    """``(row0, col0, size)`` of every interval's collocation rows and stage unknowns."""
    blocks, row = [], 0
    for lay in coll.layout:
        q = lay.stride * coll.ncol  # states and algebraic unknowns of the stage points
        for j in range(lay.ntst):
            blocks.append((row + j * q, lay.stage_slice.start + j * q, q))
        row += lay.ntst * q
    return blocks
