"""z(0) and the hat centre from a fit to the top (issue 15 item 3, issue 16 item 1)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from rodcont.dna.errors import DataError
from rodcont.dna.extract import analyse_curve, extract
from rodcont.dna.top import fit_top

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import lab_hat_curves as lab  # noqa: E402  (the independent generator)

L_LAMBDA = 48502 * 0.34


def _awkward_grid(centre, seed=0):
    """Encoder grid without 0: offset, unsorted, every turn twice (up and down), NaNs."""
    rng = np.random.default_rng(seed)
    g = np.arange(-30.0, 30.0, 0.7) + 0.03
    n = np.concatenate([g, g[::-1]])
    z = 0.8 - 1e-5 * (n - centre) ** 2  # exact parabola: the vertex is known
    perm = rng.permutation(n.size)
    n, z = n[perm], z[perm]
    z[5] = np.nan
    n[17] = np.nan
    return n, z


def test_exact_parabola_on_an_awkward_grid():
    n, z = _awkward_grid(0.37)
    assert not np.any(n == 0)
    good = np.isfinite(n) & np.isfinite(z)
    top = fit_top(n[good], z[good], half_width=20.0)
    assert top.centre_fitted and "vertex" in top.method
    # closed form: vertex (0.37, 0.8); measured errors 3e-13 turns and 1e-16
    assert top.centre_turns == pytest.approx(0.37, abs=1e-11)
    assert top.z0 == pytest.approx(0.8, abs=1e-14)
    assert top.n_points == np.count_nonzero(np.abs(n[good] - top.centre_turns) <= 20)
    # given centre: the fit's value there, i.e. the parabola at 0.5
    given = fit_top(n[good], z[good], half_width=20.0, centre=0.5)
    assert given.z0 == pytest.approx(0.8 - 1e-5 * 0.13**2, abs=1e-14)
    assert not given.centre_fitted and "centre given" in given.method
    none = fit_top(n[good], z[good], half_width=20.0, centre="none")
    assert none.centre_turns == 0 and none.z0 == pytest.approx(0.8 - 1e-5 * 0.37**2, abs=1e-14)


def test_flat_top_keeps_the_encoder_zero():
    rng = np.random.default_rng(4)
    n = np.repeat(np.arange(-10.5, 10.6, 1.0), 2)
    z = 0.8 + rng.normal(0, 1e-3, n.size)
    top = fit_top(n, z, half_width=10.0)
    assert not top.centre_fitted and top.centre_turns == 0.0
    assert "too flat" in top.method
    # value of the fit at 0: unbiased estimate of 0.8 with its standard error
    assert abs(top.z0 - 0.8) < 4 * top.z0_err
    with pytest.raises(DataError, match=r"only 4 point\(s\) \(2 distinct turns\)"):
        fit_top(n, z, half_width=0.6)
    with pytest.raises(DataError, match="centre must be"):
        fit_top(n, z, half_width=5, centre="auto")


def test_analyse_curve_without_zero_unsorted_repeated_nan():
    # plateau parabola + plectonemic line crossing it (written here, not the generator)
    n0 = np.arange(-40.0, 160.0, 1.0) + 0.13
    n = np.concatenate([n0, n0[::-1]])
    centre, z0, slope = 0.13, 0.7, -0.004
    top = z0 - 2e-6 * (n - centre) ** 2
    line = 0.95 + slope * (n - centre)
    z = np.minimum(top, line)
    rng = np.random.default_rng(2)
    perm = rng.permutation(n.size)
    n, z = n[perm], z[perm]
    z[[3, 50]] = np.nan
    a = analyse_curve(0.3, n, z, lk0=1000.0)
    assert a.n_dropped == 2
    assert a.top.centre_fitted
    assert a.centre_turns == pytest.approx(centre, abs=1e-9)  # measured 2e-13
    assert a.z0 == pytest.approx(z0, abs=1e-12)
    assert a.alpha == pytest.approx(slope * 1000.0, rel=1e-9)
    assert a.z_beta == pytest.approx(0.95, rel=1e-9)  # intercept at the centre


def test_encoder_offset_grid_extracts_with_honest_centre():
    # before the fix: "no point at zero turns, cannot get z(0)"
    curves = lab.make_dataset(
        ((0.44, 0.467, 1.92), (1.1, 0.488, 1.86)), seed=3, noise_nm=15, encoder_offset=0.13
    )
    assert not any(np.any(c.turns == 0) for c in curves)
    res = extract(
        {c.force_pN: (c.turns, c.extension_nm) for c in curves},
        length_nm=L_LAMBDA,
        kT=4.173,
        A_nm=51,
    )
    for c, x, a in zip(curves, res.forces, res.analyses, strict=True):
        assert a.top.centre_fitted
        assert abs(a.centre_turns - 0.13) < 3 * a.top.centre_err
        assert abs(x.z0 - c.z0) < 3 * x.z0_err
        assert abs(x.theta_rad - c.theta) < 3 * x.theta_rad_err
        assert abs(x.K3_over_K0 - c.k3k0) < 3 * x.K3_over_K0_err
        assert math.isfinite(x.K3_over_K0)


def test_centre_options_through_extract():
    curves = lab.make_dataset(((1.1, 0.488, 1.86),), seed=5, noise_nm=15, encoder_offset=2.0)
    data = {c.force_pN: (c.turns, c.extension_nm) for c in curves}
    kw = dict(length_nm=L_LAMBDA, kT=4.173, A_nm=51)
    fit = extract(data, **kw).forces[0]
    none = extract(data, centre="none", **kw).forces[0]
    given = extract(data, centre=2.0, top_half_width=20.0, **kw).forces[0]
    assert (
        "vertex" in fit.z0_method and abs(fit.hat_centre_turns - 2.0) < 3 * fit.hat_centre_turns_err
    )
    assert "encoder zero trusted" in none.z0_method and none.hat_centre_turns == 0.0
    assert "centre given" in given.z0_method and given.hat_centre_turns == 2.0
    assert given.z0_npoints < fit.z0_npoints
    # a 2-turn encoder offset moves the intercept (taken at n = 0) by slope x 2 turns:
    # with the centre fitted or given, the buckling point is the same within errors
    assert abs(fit.buckling_turns - given.buckling_turns) < 3 * fit.buckling_turns_err
    assert abs(none.buckling_turns - fit.buckling_turns) > 1.0
