"""Which factoriser a discretisation gets (the layer above :mod:`rodcont.linalg`,
:mod:`rodcont.banded` and :mod:`rodcont.condensation`, which import nothing from here)."""

from __future__ import annotations

from .banded import BandedBordered
from .condensation import CondensedBordered, collocation_blocks
from .linalg import BorderedMatrix, BorderedSolver

# a banded LU of the whole matrix up to this cost (N kl (kl + ku)); condensation above, where
# the interval blocks are large (measured equal at 6e5 on the elastica 20 × 4, 2× slower at
# 4e6 on the rod 10 × 4)
BANDED_FLOPS_LIMIT = 1e6


def bordered_solver(coll) -> BorderedSolver:
    """The bordered-matrix factoriser for a discretisation: a banded LU of the whole matrix
    when the interval blocks are small (Bratu, the elastica), else condensation of the
    collocation unknowns (AUTO-style) with a banded LU of the Schur complement; dense or
    sparse LU where neither applies."""
    chain = coll.chain_blocks()
    try:
        banded = BandedBordered(coll.jac_sparsity, chain)
        if banded.flops <= BANDED_FLOPS_LIMIT:
            banded.chain.sign  # noqa: B018 -- a constant of the pattern: fixed at set-up
            return banded
    except ValueError:  # band too wide
        pass
    try:
        return CondensedBordered(coll.jac_sparsity, collocation_blocks(coll), chain)
    except ValueError:  # not a collocation layout (no interval blocks): plain LU
        return BorderedMatrix(coll.jac_sparsity)
