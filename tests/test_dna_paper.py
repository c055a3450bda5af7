"""The paper's Tables 1 and 2: the kT that makes them self-consistent, and their round trip."""

import numpy as np
import pytest

from rodcont.dna.extract import derive_parameters, extract
from rodcont.dna.paper import TABLE1, TABLE2, self_consistent_kT
from rodcont.dna.synthetic import CurveSpec, generate_curves

TABLES = [TABLE1, TABLE2]


def _specs(t):
    return [
        CurveSpec(f, th, k, rho)
        for f, th, rho, k in zip(t.force, t.theta, t.rho, t.k3k0, strict=True)
    ]


def _data(curves):
    return {c.force_pN: (c.turns, c.extension_nm) for c in curves}


# kT of the first and last rows, worked out by hand (30-digit decimal arithmetic) from the
# printed rows of the paper's tables (f, theta, rho, A typed from the paper's TeX source, not
# from rodcont.dna.paper), with eq. (7) f = A kT 1.65805 theta^4 / rho^2; 16 digits given
HAND_KT = [
    (4.172937234524457, 4.169029991518798),  # Table 1: (0.25, 0.427, 6.85), (2.95, 0.507, 2.81)
    (4.172486496002228, 4.102746483101637),  # Table 2: (0.45, 0.307, 2.79), (4.3, 0.348, 1.15)
]
H_NM = 3.57

# the printed rows (f, theta, rho) typed from the paper's TeX source, and A
PRINTED = [
    (
        "51",
        [
            ("0.25", "0.427", "6.85"),
            ("0.33", "0.449", "6.60"),
            ("0.44", "0.467", "6.17"),
            ("0.57", "0.469", "5.47"),
            ("0.74", "0.504", "5.55"),
            ("1.1", "0.488", "4.26"),
            ("1.31", "0.471", "3.64"),
            ("2.2", "0.503", "3.21"),
            ("2.95", "0.507", "2.81"),
        ],
    ),
    ("57", [("0.45", "0.307", "2.79"), ("1.45", "0.319", "1.67"), ("4.3", "0.348", "1.15")]),
]


def _kT_decimal(f, th, rho, A):
    """kT = f rho^2 / (A 1.65805 theta^4) in 40-digit decimal arithmetic (eq. (7))."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = 40
        f, th, rho, A = (Decimal(str(v)) for v in (f, th, rho, A))
        return f * rho * rho / (A * Decimal("1.65805") * th**4)


@pytest.mark.parametrize("table, hand", zip(TABLES, HAND_KT, strict=True), ids=["table1", "table2"])
def test_self_consistent_kT(table, hand):
    res = self_consistent_kT(table)
    # measured relative differences <= 1.1e-16 (the 16-digit hand values): 1e-14 is ~100x
    np.testing.assert_allclose(res.per_row[[0, -1]], hand, rtol=1e-14, atol=0)
    # plugged back into the extraction chain: with K0 = A kT_row, the slope of eq. (16) built
    # from the row's own (theta, rho) and the intercept from its K3/K0 give back the row
    # (solve_theta's root, rho_from_theta, K3/K0); measured <= 7.8e-16 relative: 1e-13 (brentq
    # to xtol 1e-15 and 4 eps, then rho ~ sqrt(phi3) and K3/K0 ~ 1/cos 2theta amplify little)
    z0 = 0.8
    for f, th, rho, k, kT in zip(
        table.force, table.theta, table.rho, table.k3k0, res.per_row, strict=True
    ):
        alpha = -4 * np.pi * z0 * rho / (H_NM * np.sin(2 * th))
        zb = z0 * (1 + (1 / np.cos(2 * th) - 1) / k)
        got = derive_parameters(z0, alpha, zb, table.A_nm * kT, f, H_NM)
        np.testing.assert_allclose(got, (th, rho, k), rtol=1e-13, atol=0)
    # k_B = 1.380649e-23 J/K (exact since 2019) = 1.380649e-2 pN nm / K, i.e. the 2019
    # SI value in pN nm (1 J = 1e21 pN nm); measured equal
    assert res.temperature_K == pytest.approx(res.adopted / (1.380649e-23 * 1e21), rel=1e-15)
    # every row against 40-digit decimal arithmetic on the printed strings (not the float
    # code path nor rodcont.dna.paper's table): measured <= 2.3e-16 relative
    A_str, printed = PRINTED[TABLES.index(table)]
    dec = np.array([float(_kT_decimal(f, th, rho, A_str)) for f, th, rho in printed])
    np.testing.assert_allclose(res.per_row, dec, rtol=1e-14, atol=0)
    # 3-digit rounding: theta to +-5e-4 rad, rho to +-5e-3 nm.  Reference: the exact
    # extreme kT over the corners of each row's rounding box (kT is monotone in theta and
    # rho), in decimal arithmetic.  The code's first-order bound 2x + 4y (x = drho/rho,
    # y = dtheta/theta) must agree with it to second order: (1+x)^2/(1-y)^4 - 1 - (2x+4y)
    # = x^2 + 8xy + 10y^2 + ..., at most 0.625 (2x+4y)^2; measured 0.56 (bound^2 units)
    exact = []
    for f, th, rho in printed:
        k0 = _kT_decimal(f, th, rho, A_str)
        corners = [
            _kT_decimal(f, float(th) + a, float(rho) + b, A_str)
            for a in (-5e-4, 5e-4)
            for b in (-5e-3, 5e-3)
        ]
        exact.append(float(max(abs(c / k0 - 1) for c in corners)))
    exact = np.array(exact)
    b = res.rel_bound
    assert np.all(exact >= b) and np.all(exact - b <= 0.7 * b**2)
    # a single kT makes the table self-consistent iff it lies in every row's interval
    assert np.all(np.abs(res.adopted / res.per_row - 1) <= exact)
    lo, hi = res.interval
    assert lo <= res.adopted <= hi
    # equivalently, every pair of rows differs by no more than their rounding allows
    kt = res.per_row
    diff = np.abs(kt[:, None] / kt[None, :] - 1)
    assert np.all(diff <= exact[:, None] + exact[None, :] + exact[:, None] * exact[None, :])
    # and it is a room temperature
    assert 290 < res.temperature_K < 310


def test_tables_admit_a_common_kT():
    a, b = self_consistent_kT(TABLE1).interval, self_consistent_kT(TABLE2).interval
    assert max(a[0], b[0]) < min(a[1], b[1])


@pytest.mark.parametrize("table", TABLES, ids=["table1", "table2"])
def test_round_trip_exact_with_each_rows_kT(table):
    # with the kT of its own row, a row is exactly consistent: the round trip is exact
    res = self_consistent_kT(table)
    for spec, kT in zip(_specs(table), res.per_row, strict=True):
        (c,) = generate_curves([spec], A_nm=table.A_nm, kT=kT, length_nm=table.length_nm)
        (x,) = extract(_data([c]), length_nm=table.length_nm, kT=kT, A_nm=table.A_nm).forces
        assert x.theta_rad == pytest.approx(spec.theta_rad, rel=1e-6)
        assert x.rho_nm == pytest.approx(spec.rho_nm, rel=1e-6)
        assert x.K3_over_K0 == pytest.approx(spec.K3_over_K0, rel=1e-6)


@pytest.mark.parametrize("table", TABLES, ids=["table1", "table2"])
@pytest.mark.parametrize("fit_A", [False, True])
def test_round_trip_with_the_adopted_kT(table, fit_A):
    res = self_consistent_kT(table)
    kT = res.adopted
    curves = generate_curves(_specs(table), A_nm=table.A_nm, kT=kT, length_nm=table.length_nm)
    kw = dict(fit_persistence=True) if fit_A else dict(A_nm=table.A_nm)
    out = extract(_data(curves), length_nm=table.length_nm, kT=kT, **kw)
    assert out.A_nm == pytest.approx(table.A_nm, rel=1e-6)
    th, rho, k = table.theta, table.rho, table.k3k0
    x_th = np.array([x.theta_rad for x in out.forces])
    x_rho = np.array([x.rho_nm for x in out.forces])
    x_k = np.array([x.K3_over_K0 for x in out.forces])
    # first-order prediction of the deviation caused by the row's inconsistency
    # eps = kT_row / kT - 1 (derived by hand from eqs. (7), (15)-(17)):
    # the slope fixes q = theta^2 / sin 2theta up to sqrt(1 + eps), d ln q / d ln theta = m
    eps = res.per_row / kT - 1
    m = 2 - 2 * th / np.tan(2 * th)
    dlth = eps / (2 * m)
    p_th = th * (1 + dlth)
    p_rho = rho * (1 - eps / 2 + 2 * dlth)
    sec = 1 / np.cos(2 * th)
    p_k = k * (1 + 2 * sec * np.tan(2 * th) / (sec - 1) * th * dlth)
    second_order = 10 * eps**2 + 1e-9
    assert np.all(np.abs(x_th / p_th - 1) <= second_order)
    assert np.all(np.abs(x_rho / p_rho - 1) <= second_order)
    assert np.all(np.abs(x_k / p_k - 1) <= second_order)
    # and the values reproduce the table within its rounding, propagated the same way
    b = res.rel_bound
    tol_th = b / (2 * m)
    assert np.all(np.abs(x_th / th - 1) <= tol_th + 1e-9)
    assert np.all(np.abs(x_rho / rho - 1) <= b / 2 + 2 * tol_th + 1e-9)
    assert np.all(np.abs(x_k / k - 1) <= 2 * sec * np.tan(2 * th) / (sec - 1) * th * tol_th + 1e-9)
