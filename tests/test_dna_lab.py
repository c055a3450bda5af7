"""Lab-like hat curves (issue 16): failures end in a status, never in a silent number.

The data come from scripts/lab_hat_curves.py, written without rodcont.dna (its own
Marko-Siggia root, the link balance eq. (14) solved for Z, a rounded top, a rounded
corner, up/down sweeps with buckling hysteresis, noise, encoder offset).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from rodcont.dna.extract import extract

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import lab_hat_curves as lab  # noqa: E402  (the independent generator)

L = 48502 * 0.34
KT = 4.173


def _run(curves, **kw):
    data = {c.force_pN: (c.turns, c.extension_nm) for c in curves}
    if "A_nm" in kw and kw["A_nm"] is None:
        del kw["A_nm"]
    else:
        kw.setdefault("A_nm", 51)
    return extract(data, length_nm=L, kT=KT, **kw)


def test_rotation_range_short_of_buckling_fails():
    # issue 16: -20...+60 turns at 0.5 pN (buckling beyond the range) used to give
    # theta = 0.055 rad, rho = 0.078 nm, exit 0: the rounded top was fitted as the line
    rng = np.random.default_rng(1)
    short = lab.make_curve(0.5, 0.468, 1.9, rng=rng, n_min=-20, n_max=60)
    assert short.buckling_turns > 60
    good = lab.make_curve(1.1, 0.488, 1.86, rng=rng)
    res = _run([short, good])
    bad, ok = res.forces
    assert bad.status == "failed" and "no plectonemic regime" in bad.status_reason
    assert np.isnan(bad.theta_rad) and np.isnan(bad.rho_nm) and np.isnan(bad.K3_over_K0)
    assert ok.status == "ok" and abs(ok.theta_rad - good.theta) < 3 * ok.theta_rad_err


@pytest.mark.parametrize(
    "window, reason",
    [
        ((60.0, 200.0), "before the buckling point"),  # takes in the top and the corner
        ((100.0, 200.0), "curved"),  # takes in the corner
    ],
)
def test_manual_window_over_the_corner_fails(window, reason):
    c = lab.make_curve(1.1, 0.488, 1.86, rng=np.random.default_rng(2))
    res = _run([c], windows={1.1: window})
    (x,) = res.forces
    assert x.status == "failed" and reason in x.status_reason and np.isnan(x.K3_over_K0)
    # a window inside the plectonemic regime is accepted and right
    (y,) = _run([c], windows={1.1: (125.0, 290.0)}).forces
    assert y.status == "ok" and abs(y.K3_over_K0 - c.k3k0) < 3 * y.K3_over_K0_err


def test_window_into_the_end_plateau_fails_but_automatic_stops_before():
    c = lab.make_curve(1.1, 0.488, 1.86, rng=np.random.default_rng(3), surface_nm=6000)
    (x,) = _run([c], windows={1.1: (150.0, 298.0)}).forces
    assert x.status == "failed" and "curved" in x.status_reason
    (y,) = _run([c]).forces
    assert y.status == "ok" and abs(y.theta_rad - c.theta) < 3 * y.theta_rad_err
    assert abs(y.K3_over_K0 - c.k3k0) < 3 * y.K3_over_K0_err


def test_one_bad_force_does_not_abort_the_others():
    rng = np.random.default_rng(4)
    good = lab.make_curve(1.1, 0.488, 1.86, rng=rng)
    flipped = lab.make_curve(2.95, 0.507, 1.62, rng=rng)
    flipped.turns = -flipped.turns
    flat = lab.make_curve(0.44, 0.467, 1.92, rng=rng, n_min=-10, n_max=10)
    res = _run([flat, good, flipped])
    st = {x.force_pN: x for x in res.forces}
    assert st[1.1].status == "ok"
    assert st[2.95].status == "failed" and "flipped" in st[2.95].status_reason
    assert st[0.44].status == "failed"
    assert res.any_failed
    # the structured table carries the same
    tab = res.table()
    assert list(tab["status"]) == ["failed", "ok", "failed"]
    assert np.isnan(tab["theta_rad"][0]) and np.isfinite(tab["theta_rad"][1])


def test_extension_in_micrometres_fails_with_a_units_message():
    rng = np.random.default_rng(5)
    curves = lab.make_dataset(lab.LAMBDA_ROWS[1:3], seed=5)
    for c in curves:
        c.extension_nm = c.extension_nm * 1e-3  # um written under an nm column
    res = _run(curves)
    assert all(x.status == "failed" and "um instead of nm" in x.status_reason for x in res.forces)
    del rng


def _spread(n, scale, seed):
    """n well-spread normal draws (quantiles in random order): the coverage then tests
    the error bars, not the luck of a few offset draws."""
    from scipy.stats import norm

    return scale * np.random.default_rng(seed).permutation(norm.ppf((np.arange(n) + 0.5) / n))


@pytest.mark.parametrize(
    "fit_A, n_sets",
    [
        (False, 30),
        (True, 15),
        pytest.param(False, 100, marks=pytest.mark.slow),
        pytest.param(True, 50, marks=pytest.mark.slow),
    ],
)
def test_pulls_and_coverage_with_drift_and_offsets(fit_A, n_sets):
    """Pulls within +-3 and 2-sigma coverage over seeds, drift and offsets included.

    Rounded top and corner, up/down sweeps with 2-turn hysteresis, 15 nm noise, encoder
    offset 0.13 turn, an extension offset ~ N(0, 40 nm) and a linear drift ~ N(0, 20 nm)
    per data set; stated extension-offset uncertainty hypot(40, 20/2) nm (a drift over
    symmetric sweeps acts as half its size).  Measured (theta, rho, K3/K0): A given,
    30 sets x 2 forces: pull sd 1.02, 1.02, 0.95, 2-sigma coverage 0.93, 0.93, 0.98, max
    |pull| 2.75; 100 sets (slow): sd 1.01, 1.01, 0.94, coverage 0.955, 0.955, 0.965, max
    2.87.  A fitted, 15 sets x 4 forces: sd 0.91-0.94, coverage 0.98-1.0, max 2.07; 50
    sets (slow): sd 0.93-0.97, coverage 0.965-0.98, max 2.34.  Correlation of theta between
    the first and last force: predicted 0.980 / 0.999, measured over the sets 0.989 / 0.999
    (100 sets: 0.978 / 0.972).
    """
    rows = lab.LAMBDA_ROWS if fit_A else (lab.LAMBDA_ROWS[1], lab.LAMBDA_ROWS[3])
    offs, drifts = _spread(n_sets, 40.0, 7), _spread(n_sets, 20.0, 8)
    pulls, corr_pred, first = [], [], []
    for k in range(n_sets):
        curves = lab.make_dataset(
            rows,
            seed=100 + k,
            noise_nm=15,
            encoder_offset=0.13,
            offset_nm=offs[k],
            drift_nm=drifts[k],
        )
        kw = dict(fit_persistence=True, A_nm=None) if fit_A else {}
        res = _run(curves, extension_offset_err_nm=float(np.hypot(40, 10)), **kw)
        pp = []
        for c, x in zip(curves, res.forces, strict=True):
            assert x.status == "ok", x.status_reason
            pp.append(
                [
                    (x.theta_rad - c.theta) / x.theta_rad_err,
                    (x.rho_nm - c.rho_nm) / x.rho_nm_err,
                    (x.K3_over_K0 - c.k3k0) / x.K3_over_K0_err,
                ]
            )
        pulls += pp
        first.append([pp[0][0], pp[-1][0]])
        R = res.cov_results
        corr_pred.append(R[0, -3] / np.sqrt(R[0, 0] * R[-3, -3]))
    p = np.abs(np.array(pulls))
    assert np.all(p < 3.0), p.max(axis=0)
    cover = np.mean(p <= 2, axis=0)
    assert np.all((cover >= 0.88) & (cover <= 1.0)), cover
    # the offset correlates the forces: the seeds show the predicted correlation
    f = np.array(first)
    measured = np.corrcoef(f[:, 0], f[:, 1])[0, 1]
    assert abs(measured - np.mean(corr_pred)) < 0.15, (measured, np.mean(corr_pred))


def test_offset_without_its_systematic_is_a_bias():
    # +50 nm bead-height offset: without the stated term theta moves by many sigma (the
    # issue's finding); with it the error bar covers the shift
    rows = (lab.LAMBDA_ROWS[2],)
    a = _run(lab.make_dataset(rows, seed=9, noise_nm=15)).forces[0]
    b = _run(lab.make_dataset(rows, seed=9, noise_nm=15, offset_nm=50.0)).forces[0]
    c = _run(
        lab.make_dataset(rows, seed=9, noise_nm=15, offset_nm=50.0), extension_offset_err_nm=50.0
    ).forces[0]
    shift = abs(b.theta_rad - a.theta_rad)
    assert shift > 4 * b.theta_rad_err
    assert shift < 1.5 * c.theta_rad_err and c.theta_rad == b.theta_rad


def test_extension_offset_fitted_with_A():
    """A +150 nm offset, not declared, fitted with A over 4 forces.  Measured over 15 sets:
    offset pulls sd 0.9, theta/K3K0/z0 pulls sd 0.83/0.97/0.91, max 2.5; offset error
    1.6 nm (the generator's plateau is exactly Marko-Siggia: on real data the WLC model
    error biases a fitted offset)."""
    curves = lab.make_dataset(lab.LAMBDA_ROWS, seed=31, noise_nm=15, offset_nm=150.0)
    res = _run(curves, fit_persistence=True, A_nm=None, fit_extension_offset=True)
    d, e = res.extension_offset_fit_nm
    assert abs(d - 150.0) < 3 * e and e < 5.0
    for c, x in zip(curves, res.forces, strict=True):
        assert x.status == "ok"
        assert abs(x.theta_rad - c.theta) < 3 * x.theta_rad_err
        assert abs(x.K3_over_K0 - c.k3k0) < 3 * x.K3_over_K0_err
        assert abs(x.z0 - c.z0) < 3 * x.z0_err  # z(0) reported without the offset
    # not fitted and not declared: the same data give theta several sigma off (via A)
    bad = _run(curves, fit_persistence=True, A_nm=None)
    assert (
        max(
            abs(x.theta_rad - c.theta) / x.theta_rad_err
            for c, x in zip(curves, bad.forces, strict=True)
        )
        > 3.5
    )  # measured 3.8
    from rodcont.dna.errors import DNAError

    with pytest.raises(DNAError, match="needs fit_persistence"):
        _run(curves, fit_extension_offset=True)


def test_combined_k3k0_uses_the_shared_covariance():
    # three forces with the same true K3/K0: the combined mean is consistent with it, and with
    # A fitted and an offset uncertainty (forces positively correlated) its error exceeds
    # the naive independent-forces error
    rows = ((0.44, 0.467, 1.8), (1.1, 0.488, 1.8), (2.95, 0.507, 1.8))
    res = _run(
        lab.make_dataset(rows, seed=11, noise_nm=15),
        fit_persistence=True,
        A_nm=None,
        extension_offset_err_nm=40.0,
    )
    R = res.cov_results
    assert R[2, 5] > 0 and R[5, 8] > 0
    comb = res.combined_K3_over_K0
    assert comb.n_forces == 3 and comb.dof == 2
    assert abs(comb.value - 1.8) < 3 * comb.err
    e = np.array([x.K3_over_K0_err for x in res.forces])
    naive = 1 / np.sqrt(np.sum(1 / e**2))
    assert comb.err > 1.2 * naive
    assert comb.chi2 < 13.8  # chi2(2 dof) 99.9 % quantile
    # the mean stays within the values (the GLS mean did not: 1.50 on Table 1's
    # 1.58-2.01 with A fitted, Peelle's pertinent puzzle)
    k = np.array([x.K3_over_K0 for x in res.forces])
    assert k.min() <= comb.value <= k.max()


def test_combined_k3k0_within_the_values_on_table1():
    from rodcont.dna.paper import TABLE1
    from rodcont.dna.synthetic import CurveSpec, generate_curves

    specs = [
        CurveSpec(f, th, k)
        for f, th, k in zip(TABLE1.force, TABLE1.theta, TABLE1.k3k0, strict=True)
    ]
    cs = generate_curves(specs, A_nm=51, kT=4.173, length_nm=TABLE1.length_nm, noise_nm=20, seed=3)
    res = extract(
        {c.force_pN: (c.turns, c.extension_nm) for c in cs},
        length_nm=TABLE1.length_nm,
        kT=4.173,
        fit_persistence=True,
    )
    k = np.array([x.K3_over_K0 for x in res.forces])
    comb = res.combined_K3_over_K0
    assert k.min() <= comb.value <= k.max()
    assert comb.p_value < 1e-3 and comb.err_scaled > comb.err  # the rows differ


def test_global_fit_with_one_k3k0():
    """Four forces sharing K3/K0 = 1.8, A fitted, offsets ~ N(0, 20 nm) declared as 20 nm:
    the global fit's pulls and chi2 (3 dof).  Measured over 30 sets: pull sd 0.94 (global
    fit) and 0.93 (weighted mean), mean chi2 2.9."""
    rows = ((0.25, 0.427, 1.8), (0.44, 0.467, 1.8), (1.1, 0.488, 1.8), (2.95, 0.507, 1.8))
    n = 12
    offs = _spread(n, 20.0, 3)
    pulls, chi2 = [], []
    for k in range(n):
        curves = lab.make_dataset(rows, seed=k, noise_nm=15, encoder_offset=0.13, offset_nm=offs[k])
        res = _run(curves, fit_persistence=True, A_nm=None, extension_offset_err_nm=20.0)
        sf, cb = res.shared_fit, res.combined_K3_over_K0
        assert sf.dof == 3 and sf.theta_rad.size == 4
        pulls.append([(sf.K3_over_K0 - 1.8) / sf.K3_over_K0_err, (cb.value - 1.8) / cb.err])
        chi2.append(sf.chi2)
        # per-force angles of the global fit agree with the per-force extraction
        th = np.array([x.theta_rad for x in res.forces])
        assert np.all(
            np.abs(sf.theta_rad - th) < 0.5 * np.array([x.theta_rad_err for x in res.forces])
        )
    p = np.abs(np.array(pulls))
    assert np.all(p < 3)
    assert 0.5 < np.std(np.array(pulls)[:, 0]) < 1.5
    assert 1.5 < np.mean(chi2) < 4.5
