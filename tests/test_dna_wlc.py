"""Worm-like-chain relations, units and the persistence-length fit."""

import math

import numpy as np
import pytest

from rodcont.dna import units, wlc
from rodcont.dna.errors import DNAError


def test_printed_eq1_gives_negative_extension_at_low_force():
    # paper's eq. (1) as printed, f = 0.25 pN, A = 50 nm, kT = 4.1 pN nm
    z = wlc.z_paper_eq1_as_printed(0.25, 50.0, 4.1)
    assert z == pytest.approx(1 - math.sqrt(4 * 4.1 / (50 * 0.25)))
    assert z < 0
    # the corrected asymptote is physical there (and so is Marko-Siggia)
    assert 0 < wlc.z_asymptote(0.25, 50.0, 4.1) < 1
    assert 0 < wlc.z_marko_siggia(0.25, 50.0, 4.1) < 1


def test_marko_siggia_inverse_round_trip():
    f = np.geomspace(1e-3, 50.0, 200)
    z = wlc.z_marko_siggia(f, 50.0, 4.1)
    assert np.all(np.diff(z) > 0) and np.all((z > 0) & (z < 1))
    np.testing.assert_allclose(wlc.force_marko_siggia(z, 50.0, 4.1), f, rtol=1e-10)


def test_marko_siggia_tends_to_the_asymptote_at_high_force():
    # expanding MS (u = 1 - z, F = fA/kT): 1/(4u^2) = F - 3/4 + u, so
    # u = (4F)^-1/2 (1 + 3/(8F) - 1/(4 F^1.5) + O(F^-2)), while the asymptote is exactly
    # (4F)^-1/2: their ratio - 1 must follow the two-term expansion to O(F^-2).
    A, kT = 50.0, 4.1
    for F in (1e2, 1e3, 1e4):
        f = F * kT / A
        ratio = (1 - wlc.z_marko_siggia(f, A, kT)) / (1 - wlc.z_asymptote(f, A, kT))
        assert abs(ratio - 1 - (3 / (8 * F) - 1 / (4 * F**1.5))) < 2 / F**2
    # at the paper's largest force the two differ by well under 1 % in z
    f = 4.9
    assert abs(wlc.z_marko_siggia(f, A, kT) / wlc.z_asymptote(f, A, kT) - 1) < 1e-2


def test_marko_siggia_low_force_is_the_exact_linear_response():
    # exact WLC: <Z> = (2 A L / 3) f / kT at small f, i.e. z = 2 F / 3
    A, kT = 50.0, 4.1
    F = 1e-5
    assert wlc.z_marko_siggia(F * kT / A, A, kT) == pytest.approx(2 * F / 3, rel=1e-4)


def test_dz_dA_matches_finite_differences():
    for model in wlc.WLC_MODELS:
        f = np.array([0.3, 1.0, 4.0])
        h = 1e-4
        fd = (wlc.z_wlc(f, 50 + h, 4.1, model) - wlc.z_wlc(f, 50 - h, 4.1, model)) / (2 * h)
        np.testing.assert_allclose(wlc.dz_dA(f, 50.0, 4.1, model), fd, rtol=1e-6)


@pytest.mark.parametrize("model", wlc.WLC_MODELS)
def test_fit_persistence_recovers_A(model):
    f = np.array([0.25, 0.5, 1.1, 2.2, 4.9])
    z = wlc.z_wlc(f, 51.0, 4.17, model)
    fit = wlc.fit_persistence_length(f, z, 4.17, model=model)
    assert fit.A_nm == pytest.approx(51.0, rel=1e-9)
    # noisy: the truth within 3 sigma and sigma ~ the expected scale
    rng = np.random.default_rng(4)
    e = np.full(f.size, 2e-3)
    fit = wlc.fit_persistence_length(f, z + rng.normal(0, e), 4.17, z0_err=e, model=model)
    assert abs(fit.A_nm - 51.0) < 3 * fit.A_err
    assert 0 < fit.A_err < 5


def test_units():
    assert units.kT_from_temperature(298.15) == pytest.approx(4.1164, abs=1e-4)
    assert units.helical_pitch_nm() == pytest.approx(3.57)
    assert units.contour_length_nm(basepairs=48000) == pytest.approx(16320.0)
    assert units.contour_length_nm(length_nm=100.0) == 100.0
    assert units.sigma_from_turns(100, 3570.0, 3.57) == pytest.approx(0.1)
    with pytest.raises(DNAError):
        units.contour_length_nm(length_nm=1.0, basepairs=3)
    with pytest.raises(DNAError):
        units.kT_from_temperature(-3)
    with pytest.raises(DNAError):
        wlc.z_wlc(1.0, 50, 4.1, model="bogus")
