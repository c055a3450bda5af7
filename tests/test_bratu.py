"""Bratu: fold against the closed form θ tanh(θ/4) = 4, λ* = θ²/(2 cosh²(θ/4))."""

import math

import numpy as np
import pytest

from rodcont.problems import bratu

LSTAR = bratu.fold_lambda()


def test_closed_form_fold():
    # independent check of the closed form: λ(θ) has its maximum at θ*, and the exact solution
    # satisfies the ODE (finite differences) and the boundary conditions
    th = bratu.fold_theta()
    grid = np.linspace(th - 0.5, th + 0.5, 10001)
    lam = [bratu.lambda_of_theta(t) for t in grid]
    assert abs(grid[int(np.argmax(lam))] - th) < 1e-4  # one grid step (measured 0: the centre)
    x = np.linspace(0, 1, 2001)
    u = bratu.exact_solution(th, x)
    h = x[1] - x[0]
    upp = (u[2:] - 2 * u[1:-1] + u[:-2]) / h**2
    # measured 2.8e-6: the truncation error h² u''''/12 of the difference quotient (h = 5e-4)
    assert np.max(np.abs(upp + LSTAR * np.exp(u[1:-1]))) < 1e-5
    assert abs(u[0]) < 1e-14 and abs(u[-1]) < 1e-14
    assert math.isclose(LSTAR, 3.513830719125161, rel_tol=1e-12)


def _fold(continuer, ntst, ncol, corrector="newton", adapt=3, segments=1):
    cont, start = continuer(
        bratu.build(segments),
        ntst,
        ncol,
        ["lambda"],
        corrector=corrector,
        ds=0.1,
        ds_max=0.5,
        max_steps=60,
        adapt_every=adapt,
    )
    br = cont.follow(start)
    folds = [p for p in br.special if p.type == "LP"]
    assert len(folds) == 1, [p.label for p in br.special]
    return folds[0].params["lambda"], folds[0]


@pytest.mark.parametrize("corrector", ["newton", "ipopt"])
def test_fold_default_settings(continuer, corrector):
    lam, pt = _fold(continuer, 10, 4, corrector)
    # discretisation error of the adapted 10 x 4 mesh, the same for both correctors: measured
    # 9.5e-11 (Newton), 9.4e-11 (IPOPT)
    assert abs(lam - LSTAR) <= 1e-9
    # at the fold u'(0) = θ tanh(θ/4) = 4 exactly; measured 6.6e-10 for both
    assert abs(pt.monitors["v0"] - 4.0) < 7e-9


@pytest.mark.parametrize("ncol", [2, 3])
def test_fold_error_order_is_2ncol(continuer, ncol):
    errs = [abs(_fold(continuer, n, ncol, adapt=0)[0] - LSTAR) for n in (4, 8, 16)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    # measured orders 3.90, 3.98 (NCOL 2) and 6.03, 5.98 (NCOL 3): 0.35 (pre-asymptotic at 4)
    assert np.all(np.abs(orders - 2 * ncol) < 0.35), (errs, orders)


def test_two_segments_give_the_same_fold(continuer):
    one, _ = _fold(continuer, 10, 3, adapt=0)
    two, _ = _fold(continuer, 5, 3, adapt=0, segments=2)
    # the same discretisation (5 + 5 intervals = 10): measured 4.4e-16, and the error of
    # 10 x 3 on a uniform mesh 1.18e-7
    assert abs(one - two) < 1e-14
    assert abs(one - LSTAR) < 1.5e-6
