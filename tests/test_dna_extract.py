"""Inversion formulas, the theta root check, pluggable phi3, round trips, propagation."""

import math

import numpy as np
import pytest

from rodcont.dna import extract as ex
from rodcont.dna.errors import ExtractionError
from rodcont.dna.linear_regime import DetectionOptions
from rodcont.dna.ply import CallablePhi3, PowerLawPhi3, TablePhi3, load_phi3
from rodcont.dna.synthetic import CurveSpec, generate_curves

L48 = 48000 * 0.34
H = 3.57
SPECS = [CurveSpec(0.25, 0.427, 1.88), CurveSpec(0.74, 0.504, 2.01), CurveSpec(2.95, 0.507, 1.62)]


def _data(curves):
    return {c.force_pN: (c.turns, c.extension_nm) for c in curves}


def test_linear_part_formula_matches_link_balance():
    # eq. (14) must follow from (8), (9), (11)-(13) with epsilon = -1, and eq. (15) must be
    # its inversion: check both on numbers, not algebra
    K0, K3, rho, th, L, z0 = 210.0, 380.0, 4.0, 0.45, 1e4, 0.8
    Z0 = z0 * L
    for sigma in (0.02, 0.04):
        z = z0 * (
            1
            + K0 / K3 * (1 / math.cos(2 * th) - 1)
            - 4 * math.pi * rho * sigma / (H * math.sin(2 * th))
        )
        Z = z * L
        eps = -1.0  # positive supercoiling
        tau = -eps * K0 / (2 * rho * K3) * (math.tan(2 * th) - math.sin(2 * th))  # (9)
        d_tw = tau * L / (2 * math.pi)
        l_tails = Z * L / Z0  # (13)
        l_ply = L - l_tails  # (12), no loop
        wr = -eps * l_ply / (4 * math.pi * rho) * math.sin(2 * th)  # (11), (10)
        dlk14 = (
            L
            / (4 * math.pi * rho)
            * (K0 / K3 * (math.tan(2 * th) - math.sin(2 * th)) + math.sin(2 * th) * (1 - Z / Z0))
        )
        assert d_tw + wr == pytest.approx(dlk14, rel=1e-12)  # (8) -> (14)
        assert dlk14 / (L / H) == pytest.approx(sigma, rel=1e-12)  # (15) inverts (14)


def test_derive_parameters_inverts_the_forward_model():
    A, kT, f, th, k = 51.0, 4.17, 0.6, 0.47, 1.9
    K0 = A * kT
    phi = load_phi3()
    rho = math.sqrt(K0 * phi(th) / f)
    z0 = 0.8
    alpha = -4 * math.pi * rho * z0 / (H * math.sin(2 * th))  # eqs. (16) and (15)
    zb = z0 * (1 + (1 / k) * (1 / math.cos(2 * th) - 1))
    t2, r2, k2 = ex.derive_parameters(z0, alpha, zb, K0, f, H, phi)
    assert (t2, r2, k2) == pytest.approx((th, rho, k), rel=1e-12)


def test_theta_root_errors():
    K0, f, z0 = 51 * 4.17, 1.0, 0.85
    with pytest.raises(ExtractionError, match="not negative"):
        ex.solve_theta(+3.0, z0, K0, f, H)
    # |alpha| beyond the value at theta = pi/4 -> no root, message gives the range
    amax = 4 * math.pi * z0 * math.sqrt(K0 * 1.65805 * (math.pi / 4) ** 4 / f) / H
    with pytest.raises(ExtractionError, match="no root"):
        ex.solve_theta(-1.01 * amax, z0, K0, f, H)
    assert 0 < ex.solve_theta(-0.99 * amax, z0, K0, f, H) < math.pi / 4
    # a non-monotone phi3 gives two roots -> refused
    bumpy = CallablePhi3(lambda t: 1.65805 * t**4 * (1 + 30 * np.exp(-(((t - 0.35) / 0.03) ** 2))))
    t_probe = 0.30
    a = -4 * math.pi * z0 * math.sqrt(K0 * bumpy(t_probe) / f) / (H * math.sin(2 * t_probe))
    with pytest.raises(ExtractionError, match="roots"):
        ex.solve_theta(a, z0, K0, f, H, bumpy)
    with pytest.raises(ExtractionError, match="not above"):
        ex.derive_parameters(z0, -10.0, 0.99 * z0, K0, f, H)


def test_phi3_table_and_callable_agree_with_paper(tmp_path):
    th = np.linspace(0.05, 0.75, 141)
    p = tmp_path / "phi.csv"
    p.write_text("theta,phi\n" + "".join(f"{float(a)!r},{float(1.65805 * a**4)!r}\n" for a in th))
    table = load_phi3(str(p))
    assert isinstance(table, TablePhi3)
    call = load_phi3(lambda t: 1.65805 * t**4)
    paper = load_phi3("paper")
    assert isinstance(paper, PowerLawPhi3)
    tt = np.linspace(0.06, 0.74, 50)
    # cubic spline, h = 0.005 rad: |err| <= (5/384) h^4 max|phi^(4)| = (5/384) h^4 24 c;
    # relative to c theta^4 that is 1.5e-5 at theta = 0.06 (smaller above)
    np.testing.assert_allclose(table(tt), paper(tt), rtol=2e-5)
    pchip = TablePhi3(th, 1.65805 * th**4, method="pchip")
    np.testing.assert_allclose(pchip(tt), paper(tt), rtol=1e-3)
    np.testing.assert_allclose(call(tt), paper(tt), rtol=1e-14)
    curves = generate_curves(SPECS, A_nm=51, kT=4.17, length_nm=L48)
    ref = ex.extract(_data(curves), length_nm=L48, kT=4.17, A_nm=51)
    for phi, tol in ((table, 1e-5), (call, 1e-10)):
        r = ex.extract(_data(curves), length_nm=L48, kT=4.17, A_nm=51, phi3=phi)
        for a, b in zip(r.forces, ref.forces, strict=True):
            assert a.theta_rad == pytest.approx(b.theta_rad, rel=tol)
            assert a.rho_nm == pytest.approx(b.rho_nm, rel=tol)
    # a table that does not reach the root is reported, per force
    p.write_text("theta,phi\n0.05,1e-5\n0.2,0.0026\n")
    bad = ex.extract(_data(curves), length_nm=L48, kT=4.17, A_nm=51, phi3=str(p))
    for x in bad.forces:
        assert x.status == "failed" and "no root" in x.status_reason
        assert np.isnan(x.theta_rad) and np.isnan(x.K3_over_K0)
    assert bad.any_failed


@pytest.mark.parametrize("wlc_model", ["marko-siggia", "asymptote"])
@pytest.mark.parametrize("fit_A", [False, True])
def test_noise_free_round_trip(wlc_model, fit_A):
    specs = sorted(SPECS + [CurveSpec(1.31, 0.33, 0.9)], key=lambda s: s.force_pN)
    curves = generate_curves(specs, A_nm=51, kT=4.17, length_nm=L48, wlc_model=wlc_model)
    kw = dict(fit_persistence=True) if fit_A else dict(A_nm=51)
    r = ex.extract(_data(curves), length_nm=L48, kT=4.17, wlc_model=wlc_model, **kw)
    assert r.A_nm == pytest.approx(51, rel=1e-6)
    for c, x in zip(curves, r.forces, strict=True):
        assert x.theta_rad == pytest.approx(c.theta_rad, rel=1e-6)
        assert x.rho_nm == pytest.approx(c.rho_nm, rel=1e-6)
        assert x.K3_over_K0 == pytest.approx(c.K3_over_K0, rel=1e-6)
        assert x.slope == pytest.approx(c.slope, rel=1e-6)
        assert x.intercept == pytest.approx(c.intercept, rel=1e-6)
        # the automatic window lies beyond the generator's transition (exact line there)
        sig_lin = c.sigma_buckle * 1.3 * L48 / H
        assert x.window_turns_min >= sig_lin - 1e-9
        assert x.window_auto


def test_manual_window_override():
    curves = generate_curves(SPECS, A_nm=51, kT=4.17, length_nm=L48)
    c = curves[1]
    r = ex.extract(
        _data(curves), length_nm=L48, kT=4.17, A_nm=51, windows={c.force_pN: (200.0, 300.0)}
    )
    x = r.forces[1]
    assert not x.window_auto and 200 <= x.window_turns_min and x.window_turns_max <= 300
    assert x.theta_rad == pytest.approx(c.theta_rad, rel=1e-9)
    # a window inside the transition is really used, and refused: it starts before the
    # buckling point and is curved (issue 16: it used to give a wrong theta silently)
    sb = c.sigma_buckle * L48 / H
    r2 = ex.extract(
        _data(curves), length_nm=L48, kT=4.17, A_nm=51, windows={c.force_pN: (0.75 * sb, 1.25 * sb)}
    )
    bad = r2.forces[1]
    assert bad.status == "failed" and "before the buckling point" in bad.status_reason
    assert "curved" in bad.status_reason and np.isnan(bad.theta_rad)
    assert bad.window_turns_min >= 0.75 * sb and not bad.window_auto
    assert [x.status for x in r2.forces] == ["ok", "failed", "ok"]


def test_linearised_uncertainty_matches_monte_carlo():
    curves = generate_curves(SPECS, A_nm=51, kT=4.17, length_nm=L48, noise_nm=15, seed=11)
    for kw in (dict(A_nm=51, A_err=1.0), dict(fit_persistence=True)):
        r = ex.extract(_data(curves), length_nm=L48, kT=4.17, **kw)
        mc = ex.monte_carlo_uncertainties(r, n_samples=4000, seed=1)
        lin = np.array([[x.theta_rad_err, x.rho_nm_err, x.K3_over_K0_err] for x in r.forces])
        # 4000 samples: the MC standard deviation itself is known to ~1.1 %; allow
        # 3 % + that for the non-linearity of the inversion at this noise level
        np.testing.assert_allclose(mc, lin, rtol=0.05)


def test_detection_options_are_used():
    curves = generate_curves(SPECS, A_nm=51, kT=4.17, length_nm=L48, n_points=61)
    r = ex.extract(
        _data(curves), length_nm=L48, kT=4.17, A_nm=51, options=DetectionOptions(guard_fraction=0.5)
    )
    r0 = ex.extract(_data(curves), length_nm=L48, kT=4.17, A_nm=51)
    assert all(
        a.window_npoints < b.window_npoints for a, b in zip(r.forces, r0.forces, strict=True)
    )


def test_uniform_ply_closed_form_as_phi3():
    """The rod model's closed-form ply law can replace the paper's fit: round trip exact, and
    on the paper's own Table 1 it gives angles a few percent smaller (docs/rod_theory.md)."""
    import numpy as np

    from rodcont.dna.extract import solve_theta
    from rodcont.dna.ply import load_phi3
    from rodcont.rod.ply import ply_state

    phi = load_phi3("uniform-ply")
    th = np.linspace(0.1, 0.7, 7)
    # (a) virtual work, derived independently: minimise V = K0 sin^4(th) l / (2 rho^2)
    # + K3 tau^2 L / 2 - f (L - l) at fixed link 2 pi n = tau L - eps l sin(2 th) / (2 rho);
    # dV/dth = 0 gives eps K3 tau = -2 K0 sin^3 cos / (rho cos 2th), then dV/dl = 0 gives
    # f rho^2 / K0 = sin^4 (2 cos^2 / cos 2th - 1/2)
    virtual_work = np.sin(th) ** 4 * (2 * np.cos(th) ** 2 / np.cos(2 * th) - 0.5)
    # (b) the Hamiltonian of the strand's fields (ply_state: curvature, M3, F_phi), for any
    # rho, K0, K3 and chirality (phi is independent of them)
    for rho, K0, K3, eps in ((1.3, 2.0, 1.7, 1), (0.4, 205.0, 328.0, -1)):
        ham = np.array([ply_state(t, rho, K0, K3, eps)["f"] for t in th]) * rho**2 / K0
        np.testing.assert_allclose(phi(th), ham, rtol=1e-14, atol=0)  # measured <= 5.6e-16
    np.testing.assert_allclose(phi(th), virtual_work, rtol=1e-14, atol=0)  # measured 2.2e-16
    # (c) Taylor series worked out by hand: sin^4 = t^4 - 2t^6/3 + t^8/5 - 34t^10/945,
    # 1/2 + sec 2t = 3/2 + 2t^2 + 10t^4/3 + 244t^6/45 -> 3/2 t^4 + t^6 + 23/10 t^8 + 1117/315 t^10;
    # the remainder is the t^12 term, measured 5.79 t^12 (3.86 t^8 relative): bound 5 t^8
    ts = np.array([0.02, 0.04, 0.08])
    series = 1.5 * ts**4 + ts**6 + 2.3 * ts**8 + 1117 / 315 * ts**10
    assert np.all(np.abs(phi(ts) / series - 1) < 5 * ts**8)
    paper = load_phi3("paper")
    # the same measured slope read with both laws: theta from the closed form is smaller
    # wherever the closed form exceeds the fit (theta > 0.344)
    kw = dict(z0=0.8, force_pN=1.0, K0=50 * 4.1, pitch_nm=3.57)
    alpha = -4 * np.pi * 0.8 / (3.57 * np.sin(2 * 0.47)) * np.sqrt(50 * 4.1 * paper(0.47) / 1.0)
    t_paper = solve_theta(alpha, phi3=paper, **kw)
    t_ply = solve_theta(alpha, phi3=phi, **kw)
    assert abs(t_paper - 0.47) < 1e-14  # measured 1.1e-16 (brentq to xtol 1e-15)
    assert 0.94 * t_paper < t_ply < t_paper
