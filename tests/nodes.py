"""Shared test helper: collocation-like nodes for piecewise-polynomial test curves."""

import numpy as np


def piece_nodes(breaks, p):
    """Chebyshev--Lobatto nodes on each piece (shared end nodes): a collocation-like mesh."""
    u = 0.5 * (1 - np.cos(np.pi * np.arange(p + 1) / p))
    s = [breaks[0]]
    for a, b in zip(breaks[:-1], breaks[1:], strict=True):
        s.extend(a + (b - a) * u[1:])
    return np.array(s)
