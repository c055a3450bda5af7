"""Seeded noisy trials: the reported uncertainties must cover the truth as advertised.

For honest standard errors a +-2 sigma interval covers the truth with probability
~0.95 (0.954 for a normal pull, a little less for the t-distributed window fits), a
+-1 sigma interval with ~0.68.  With n = 360 forces per case the observed count is
binomial; the thresholds are binomial quantiles at 1e-3, so the test fails with
probability < 0.1 % if the true 2-sigma coverage is at least 0.92 and the true 1-sigma
coverage lies in [0.62, 0.74].  It catches standard errors under-estimated by more than
about 35 % (2-sigma coverage then <= 0.87) or over-estimated by more than about 50 %
(1-sigma coverage then >= 0.87).  Measured (this seed set): 2-sigma 0.95 (Table 1 setup)
and 0.93-0.94 (Table 2 setup), 1-sigma 0.62-0.69.
"""

import numpy as np
import pytest
from scipy.stats import binom

from rodcont.dna.extract import extract
from rodcont.dna.paper import TABLE1, TABLE2, self_consistent_kT
from rodcont.dna.synthetic import CurveSpec, generate_curves

CASES = {
    # 48 kbp (L = 16.3 um) with 30 nm rms noise; 11 kbp (L = 3.7 um) with 10 nm
    "table1": (TABLE1, [0, 5, 8], 30.0, 120),
    "table2": (TABLE2, [0, 1, 2], 10.0, 120),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_noisy_coverage(case):
    table, rows, noise, trials = CASES[case]
    kT = self_consistent_kT(table).adopted
    specs = [CurveSpec(table.force[i], table.theta[i], table.k3k0[i]) for i in rows]
    pulls = []
    for seed in range(trials):
        curves = generate_curves(
            specs,
            A_nm=table.A_nm,
            kT=kT,
            length_nm=table.length_nm,
            noise_nm=noise,
            seed=1000 + seed,
        )
        res = extract(
            {c.force_pN: (c.turns, c.extension_nm) for c in curves},
            length_nm=table.length_nm,
            kT=kT,
            A_nm=table.A_nm,
        )
        for c, x in zip(curves, res.forces, strict=True):
            pulls.append(
                [
                    (x.theta_rad - c.theta_rad) / x.theta_rad_err,
                    (x.rho_nm - c.rho_nm) / x.rho_nm_err,
                    (x.K3_over_K0 - c.K3_over_K0) / x.K3_over_K0_err,
                    (x.slope - c.slope) / x.slope_err,
                    (x.intercept - c.intercept) / x.intercept_err,
                ]
            )
    pulls = np.abs(np.array(pulls))
    n = pulls.shape[0]
    lo2 = binom.ppf(1e-3, n, 0.92)
    lo1, hi1 = binom.ppf(1e-3, n, 0.62), binom.isf(1e-3, n, 0.74)
    in2 = np.sum(pulls <= 2, axis=0)
    in1 = np.sum(pulls <= 1, axis=0)
    names = ["theta", "rho", "K3/K0", "slope", "intercept"]
    for name, c2, c1 in zip(names, in2, in1, strict=True):
        assert c2 >= lo2, f"{name}: 2-sigma coverage {c2}/{n} below {lo2}"
        assert lo1 <= c1 <= hi1, f"{name}: 1-sigma coverage {c1}/{n} outside [{lo1}, {hi1}]"
