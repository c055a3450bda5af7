"""Automatic detection of the linear (plectonemic) regime."""

import numpy as np
import pytest

from rodcont.dna.errors import NoLinearRegimeError
from rodcont.dna.linear_regime import DetectionOptions, detect_linear_regime, robust_noise
from rodcont.dna.synthetic import model_curve


def _curve(noise=0.0, seed=0, n=80, end_flatten=False):
    x = np.linspace(0, 100, n)
    z0, slope, intercept, w = 0.8, -0.01, 1.1, 8.0  # buckling at n = 30, line from 38
    z = model_curve(x, z0, slope, intercept, w)
    if end_flatten:  # bead touching the surface
        z = np.maximum(z, 0.35)
    rng = np.random.default_rng(seed)
    return x, z + rng.normal(0, noise, x.size) if noise else z


def test_robust_noise_estimate():
    x, z = _curve()
    rng = np.random.default_rng(3)
    est = [robust_noise(x, z + rng.normal(0, 1e-3, x.size)) for _ in range(50)]
    # MAD of ~78 deviations: relative scatter of one estimate ~ 0.13; mean of 50 ~ 2 %
    assert np.mean(est) == pytest.approx(1e-3, rel=0.06)
    assert robust_noise(x, z) < 1e-12


def test_noise_free_window_is_the_exact_line():
    x, z = _curve()
    fit = detect_linear_regime(x, z)
    assert fit.x_min >= 38 - 1e-9 and fit.x_max == pytest.approx(100)
    assert fit.slope == pytest.approx(-0.01, rel=1e-10)
    assert fit.intercept == pytest.approx(1.1, rel=1e-10)


def test_window_stops_before_an_end_plateau():
    x, z = _curve(end_flatten=True)  # line reaches 0.35 at n = 75
    fit = detect_linear_regime(x, z)
    assert fit.x_max <= 75 and fit.x_min >= 38 - 1e-9
    assert fit.slope == pytest.approx(-0.01, rel=1e-10)


def test_noisy_detection_and_order_invariance():
    x, z = _curve(noise=2e-3, seed=5)
    perm = np.random.default_rng(1).permutation(x.size)
    a = detect_linear_regime(x, z)
    b = detect_linear_regime(x[perm], z[perm])
    assert a.slope == b.slope and a.x_min == b.x_min
    assert abs(a.slope + 0.01) < 4 * a.slope_err
    # negative turns are ignored
    xs = np.concatenate([-x[1:], x])
    zs = np.concatenate([z[1:] + 0.3, z])
    c = detect_linear_regime(xs, zs)
    assert c.slope == a.slope


def test_no_linear_regime():
    x = np.linspace(0, 100, 60)
    with pytest.raises(NoLinearRegimeError, match="does not decrease"):
        detect_linear_regime(x, np.full(x.size, 0.8) + 1e-4 * np.sin(x))
    with pytest.raises(NoLinearRegimeError, match="only"):
        detect_linear_regime(x[:5], np.full(5, 0.8))
    # a curve that keeps bending (parabola after buckling) has no straight window
    z = 0.8 - 1e-4 * np.maximum(0, x - 20) ** 2
    with pytest.raises(NoLinearRegimeError, match="straight"):
        detect_linear_regime(x, z, DetectionOptions(noise=1e-5))
