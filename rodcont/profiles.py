"""State profiles of a computed solution, callable at any arc length (as scipy's ``solve_bvp``
gives ``sol.sol(x)``), kept in every ``solutions/<LABEL>.npz`` and readable without the problem.

A profile stores, per segment, its σ-mesh, the collocation polynomials' coefficients (mesh and
stage values on each interval) and its length ℓ at the point's parameters, so that it
evaluates exactly the piecewise polynomials of the discretisation::

    from rodcont.profiles import load_profile
    prof = load_profile("out/bratu/solutions/LP1.npz")
    prof(np.linspace(0, 1, 101))            # (states, points) of the only segment
    prof.state("u", 0.5)                    # one state
    prof(s, segment="tail")                 # several segments: name one
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .collocation import Basis

PREFIX = "profile_"


@dataclass
class SegmentProfile:
    """The piecewise polynomial of one segment: ``mesh`` (NTST+1) in σ, ``coeffs``
    (NTST, m+1, n) at τ = (0, c_1 … c_m) of each interval, ``length`` ℓ (s = ℓ σ)."""

    name: str
    states: list[str]
    mesh: np.ndarray
    coeffs: np.ndarray
    length: float


class Profile:
    """Callable state profiles of one solution.

    Parameters
    ----------
    segments
        One :class:`SegmentProfile` per segment, in the problem's order.
    ncol
        Collocation points per interval (the polynomials have degree ``ncol``).
    params
        The solution's parameter values.
    """

    def __init__(self, segments: list[SegmentProfile], ncol: int, params: dict[str, float]):
        self.segments = segments
        self.ncol = ncol
        self.params = params
        self._basis = Basis.gauss(ncol)

    @property
    def segment_names(self) -> list[str]:
        return [s.name for s in self.segments]

    def _segment(self, segment: str | None) -> SegmentProfile:
        if segment is None:
            if len(self.segments) != 1:
                raise KeyError(f"{len(self.segments)} segments: name one of {self.segment_names}")
            return self.segments[0]
        for s in self.segments:
            if s.name == segment:
                return s
        raise KeyError(f"no segment {segment!r}; segments: {self.segment_names}")

    def states(self, segment: str | None = None) -> list[str]:
        """State names of a segment."""
        return list(self._segment(segment).states)

    def __call__(self, s, segment: str | None = None) -> np.ndarray:
        """States at arc lengths ``s`` ∈ [0, ℓ] of a segment, shape (n_states, len(s)) as
        ``solve_bvp``'s ``sol.sol(x)`` (values outside extend the end polynomials)."""
        seg = self._segment(segment)
        return self.at_sigma(np.asarray(s, float) / seg.length, seg.name)

    def at_sigma(self, sigma, segment: str | None = None) -> np.ndarray:
        """States at σ = s/ℓ ∈ [0, 1] of a segment, shape (n_states, len(σ))."""
        seg = self._segment(segment)
        sigma = np.atleast_1d(np.asarray(sigma, float))
        j = np.searchsorted(seg.mesh[1:-1], sigma, side="right")
        tau = (sigma - seg.mesh[j]) / (seg.mesh[j + 1] - seg.mesh[j])
        L = self._basis.values(tau)
        return np.einsum("ai,ain->na", L, seg.coeffs[j])

    def state(self, name: str, s, segment: str | None = None) -> np.ndarray:
        """One state at arc lengths ``s``."""
        seg = self._segment(segment)
        if name not in seg.states:
            raise KeyError(f"segment {seg.name!r} has no state {name!r} (has {seg.states})")
        return self(s, seg.name)[seg.states.index(name)]

    def arrays(self) -> dict[str, np.ndarray]:
        """The profile as named arrays (what :func:`load_profile` reads back)."""
        out: dict[str, np.ndarray] = {
            f"{PREFIX}ncol": np.array(self.ncol),
            f"{PREFIX}segments": np.array(self.segment_names),
        }
        for i, s in enumerate(self.segments):
            out[f"{PREFIX}{i}_states"] = np.array(s.states)
            out[f"{PREFIX}{i}_mesh"] = s.mesh
            out[f"{PREFIX}{i}_coeffs"] = s.coeffs
            out[f"{PREFIX}{i}_length"] = np.array(s.length)
        return out


def profile_of(coll, u: np.ndarray, mesh: np.ndarray, params: dict[str, float]) -> Profile:
    """The :class:`Profile` of the unknown vector ``u`` of discretisation ``coll`` on ``mesh``."""
    segs = []
    for si, seg in enumerate(coll.bvp.segments):
        ell = seg.length(params) if callable(seg.length) else seg.length
        xm, Xs = coll.unpack(u, si)
        coeffs = np.concatenate([xm[:-1, None, :], Xs], axis=1)
        segs.append(
            SegmentProfile(
                seg.name,
                list(seg.states),
                np.array(coll.segment_mesh(mesh, si), float),
                np.array(coeffs, float),
                float(ell),
            )
        )
    return Profile(segs, coll.ncol, dict(params))


def load_profile(path: str | os.PathLike) -> Profile:
    """The state profiles of a labelled solution (``DIR/solutions/<LABEL>.npz``).

    Raises
    ------
    ValueError
        If the file holds no profile (written by a rodcont older than the profiles).
    """
    with np.load(path, allow_pickle=False) as z:
        if f"{PREFIX}ncol" not in z.files:
            raise ValueError(
                f"{path}: no state profile in this file (written by an older "
                "rodcont; rerun to get one)"
            )
        names = z[f"{PREFIX}segments"].tolist()
        segs = [
            SegmentProfile(
                nm,
                z[f"{PREFIX}{i}_states"].tolist(),
                z[f"{PREFIX}{i}_mesh"],
                z[f"{PREFIX}{i}_coeffs"],
                float(z[f"{PREFIX}{i}_length"]),
            )
            for i, nm in enumerate(names)
        ]
        params = dict(zip(z["param_names"].tolist(), z["param_values"].tolist(), strict=True))
        return Profile(segs, int(z[f"{PREFIX}ncol"]), params)


def plot_profile(path: str | os.PathLike, out: str | os.PathLike | None = None) -> str:
    """Draw every state of a labelled solution against arc length (one panel per segment);
    returns the file written (default: beside the solution, ``profile_<LABEL>.png``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = os.fspath(path)
    prof = load_profile(path)
    label = os.path.splitext(os.path.basename(path))[0]
    n = len(prof.segments)
    fig, axes = plt.subplots(1, n, figsize=(5 * n, 3.6), squeeze=False)
    for ax, seg in zip(axes[0], prof.segments, strict=True):
        s = np.linspace(0.0, seg.length, 400)
        X = prof(s, seg.name)
        for name, x in zip(seg.states, X, strict=True):
            ax.plot(s, x, label=name)
        ax.set_xlabel(f"s ({seg.name})" if n > 1 else "s")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{label}: " + ", ".join(f"{k} = {v:.6g}" for k, v in prof.params.items()))
    fig.tight_layout()
    out = (
        os.fspath(out)
        if out is not None
        else os.path.join(
            os.path.dirname(os.path.dirname(os.path.abspath(path))), f"profile_{label}.png"
        )
    )
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
