#!/usr/bin/env python3
"""Per-point cost of per-segment discretisations (issue 11, item 2).

Cases (NCOL = 4, Newton with the chord step, mesh adapted every 3 steps):

* Bratu on [0, 1] as one segment of NTST 40, as two segments [0, ½], [½, 1] of 20 + 20 and
  of 10 + 30 (the same number of unknowns to within two mesh values): the banded LU of the
  whole matrix; the fold error against the closed form beside the cost.
* A chain of integrators in two segments with 4 and 7 states (x_i' = x_{i+1}, the last
  x' = −λ e^{x_0}), NTST 20 + 20: interval blocks of 16 and 28 rows, condensed (each size a
  batch) — against the same discretisation factorised by the generic sparse LU (what mixed
  block sizes fell back to before), and against the 7 + 7 chain (one block size).

Per-point cost = continuation wall time / points (medians of ``--repeats`` runs; the problems'
Newton iteration counts differ); the linear algebra alone = one factorisation with a
right-hand side at the last point (best of 100 calls per run, best over the runs). The
machine may be shared: the 1-minute load average before and after is recorded.

    python scripts/bench_segments.py [--repeats 5] [--out benchmarks/bench_segments.json]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import time
from pathlib import Path

import casadi as ca
import numpy as np

from rodcont.bvp import BVP
from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import make_corrector
from rodcont.linalg import BorderedMatrix
from rodcont.problems import bratu
from rodcont.runner import initial_guess


def bratu_two(cut: float = 0.5) -> BVP:
    prob = BVP("bratu2", parameters={"lambda": 0.0})
    for name, ell in (("left", cut), ("right", 1.0 - cut)):
        prob.add_segment(
            name,
            ["u", "v"],
            lambda s, x, p: [x["v"], -p["lambda"] * ca.exp(x["u"])],
            length=ell,
            guess=lambda s, p: np.zeros((len(s), 2)),
        )
    prob.add_conditions("dirichlet", lambda a, b, p: [a["left", "u"], b["right", "u"]])
    prob.glue("left", "right")
    return prob


def chain(n_a: int, n_b: int) -> BVP:
    """Two segments with n_a and n_b states (as tests/test_segments.py)."""
    prob = BVP("chain", parameters={"lambda": 0.5})

    def rhs(names):
        return lambda s, x, p: [x[k] for k in names[1:]] + [-p["lambda"] * ca.exp(x[names[0]])]

    a, b = [f"x{i}" for i in range(n_a)], [f"x{i}" for i in range(n_b)]
    prob.add_segment("a", a, rhs(a), length=0.4, guess=lambda s, p: np.zeros((len(s), n_a)))
    prob.add_segment("b", b, rhs(b), length=0.6, guess=lambda s, p: np.zeros((len(s), n_b)))
    n_glue, n_left = min(n_a, n_b), n_a // 2
    prob.add_conditions("left", lambda x0, x1, p: [x0["a", k] for k in a[:n_left]])
    prob.glue("a", "b", b[:n_glue])
    prob.add_conditions(
        "right", lambda x0, x1, p: [x1["b", k] for k in b[: n_a + n_b - n_left - n_glue]]
    )
    return prob


CASES = {  # name: (problem factory, ntst, settings, generic sparse LU)
    "bratu 1 x 40": (bratu.build, 40, {}, False),
    "bratu 2 x 20": (bratu_two, 20, {}, False),
    "bratu 10 + 30": (bratu_two, {"left": 10, "right": 30}, {}, False),
    "chain 4 + 7, 20 + 20, condensed": (lambda: chain(4, 7), 20, {"ds": 0.05}, False),
    "chain 4 + 7, 20 + 20, sparse LU": (lambda: chain(4, 7), 20, {"ds": 0.05}, True),
    "chain 7 + 7, 20 + 20, condensed": (lambda: chain(7, 7), 20, {"ds": 0.05}, False),
}


def one_run(name: str) -> dict:
    build, ntst, extra, generic = CASES[name]
    prob = build()
    coll = Collocation(prob, ntst, 4, ["lambda"])
    st = {"ds": 0.1, "ds_max": 0.5, "max_steps": 60, "adapt_every": 3, **extra}
    cont = Continuer(
        coll, make_corrector("newton", 1e-8, 8), Settings("lambda", **st), prob.parameters
    )
    if generic:  # the fallback mixed block sizes took before condensation grouped them
        cont.bm = BorderedMatrix(coll.jac_sparsity)
        cont.corr.setup(coll, cont.ev, cont.bm)
    start = cont.start(initial_guess(coll, prob, cont.mesh))
    t0 = time.perf_counter()
    br = cont.follow(start)
    wall = time.perf_counter() - t0
    lp = [p for p in br.special if p.type == "LP"]
    # one factorisation with a right-hand side (the Newton corrector's call) at the last
    # point: the linear algebra alone, best of 100 (robust to a loaded machine)
    _, jnz = cont.ev(br.points[-1].u)
    jnz, border, rhs = jnz.copy(), cont.W * br.points[-1].tangent, np.ones(coll.size)
    times = []
    for _ in range(100):
        t1 = time.perf_counter()
        cont.bm.factor(jnz, border, rhs)
        times.append(time.perf_counter() - t1)
    out = {
        "factor_us": 1e6 * min(times),
        "case": name,
        "ntst": list(coll.ntsts),
        "states": [s.n for s in prob.segments],
        "unknowns": coll.size,
        "solver": type(cont.bm).__name__,
        "points": len(br.points),
        "wall_s": wall,
        "ms_per_point": 1e3 * wall / len(br.points),
        "newton_iterations": cont.stats.newton_iterations,
    }
    if prob.name.startswith("bratu"):
        out["fold_error"] = lp[0].params["lambda"] - bratu.fold_lambda() if lp else None
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--out",
        default="benchmarks/bench_segments.json",
        help="JSON results; the Markdown table goes beside it (.md)",
    )
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    load_before = os.getloadavg()[0]
    rows = []
    for name in CASES:
        one_run(name)  # warm-up (first-call costs)
        runs = [one_run(name) for _ in range(args.repeats)]
        row = dict(runs[-1])
        row["ms_per_point"] = statistics.median(r["ms_per_point"] for r in runs)
        row["ms_per_point_runs"] = [round(r["ms_per_point"], 4) for r in runs]
        row["wall_s"] = statistics.median(r["wall_s"] for r in runs)
        row["factor_us"] = min(r["factor_us"] for r in runs)
        rows.append(row)
        print(
            f"{name:34s} {row['solver']:18s} {row['points']:3d} points "
            f"{row['ms_per_point']:7.3f} ms/point {row['factor_us']:8.1f} µs/factorisation",
            flush=True,
        )
    load_after = os.getloadavg()[0]
    from rodcont.results import versions

    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "repeats": args.repeats,
        "load_1min_before": load_before,
        "load_1min_after": load_after,
        "cpus": os.cpu_count(),
        "versions": versions(),
    }
    with open(args.out, "w") as fh:
        json.dump({"rows": rows, **meta}, fh, indent=2)
    text = table(rows, meta)
    with open(str(args.out).rsplit(".", 1)[0] + ".md", "w") as fh:
        fh.write(text)
    print()
    print(text)
    return 0


def table(rows, meta) -> str:
    out = [
        f"Medians of {meta['repeats']} runs, NCOL = 4; load average "
        f"{meta['load_1min_before']:.1f} before, {meta['load_1min_after']:.1f} after "
        f"({meta['cpus']} CPUs).",
        "",
        "| case | states | NTST | unknowns | solver | points | Newton its | ms / point | "
        "µs / factorisation | fold error |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        fe = r.get("fold_error")
        out.append(
            f"| {r['case']} | {'+'.join(map(str, r['states']))} | "
            f"{'+'.join(map(str, r['ntst']))} | {r['unknowns']} | {r['solver']} | "
            f"{r['points']} | {r['newton_iterations']} | {r['ms_per_point']:.3f} | "
            f"{r['factor_us']:.0f} | "
            f"{'' if fe is None else f'{fe:+.1e}'} |"
        )
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
