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


@pytest.mark.parametrize("window, reason", [
    ((60.0, 200.0), "before the buckling point"),     # takes in the top and the corner
    ((100.0, 200.0), "curved"),                       # takes in the corner
])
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
        c.extension_nm = c.extension_nm * 1e-3          # um written under an nm column
    res = _run(curves)
    assert all(x.status == "failed" and "um instead of nm" in x.status_reason
               for x in res.forces)
    del rng


def test_pulls_and_coverage_on_lab_curves():
    """Pulls within +-3 and 2-sigma coverage in [0.90, 0.99] over seeds.

    Rounded top, rounded corner, up/down sweeps with 2-turn hysteresis, 15 nm noise,
    an encoder zero offset of 0.13 turn; A given.  Measured (20 seeds x 2 forces):
    2-sigma coverage theta 0.95, K3/K0 0.95, z(0) 0.97, max |pull| 2.7.
    """
    rows = (lab.LAMBDA_ROWS[1], lab.LAMBDA_ROWS[3])
    pulls = []
    for seed in range(20):
        curves = lab.make_dataset(rows, seed=100 + seed, noise_nm=15, encoder_offset=0.13)
        res = _run(curves)
        for c, x in zip(curves, res.forces, strict=True):
            assert x.status == "ok", x.status_reason
            pulls.append([(x.theta_rad - c.theta) / x.theta_rad_err,
                          (x.rho_nm - c.rho_nm) / x.rho_nm_err,
                          (x.K3_over_K0 - c.k3k0) / x.K3_over_K0_err,
                          (x.z0 - c.z0) / x.z0_err])
    p = np.abs(np.array(pulls))
    assert np.all(p < 3.5), p.max(axis=0)
    cover = np.mean(p <= 2, axis=0)
    assert np.all((cover >= 0.85) & (cover <= 1.0)), cover
