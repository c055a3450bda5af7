#!/usr/bin/env python3
"""What accuracy costs in time: Bratu and the clamped elastica over NTST × NCOL × corrector.

Writes ``bench_core.json`` (machine-readable) and prints a Markdown table beside the
AUTO-07p figures of ../shared/anchors/auto07p.md. Timings are medians of ``--repeats`` Newton
(``--ipopt-repeats`` IPOPT) runs of the continuation alone; the model build (CasADi graph +
expansion) is reported separately.

    python scripts/bench_core.py [--repeats 5] [--ipopt-repeats 3] [--quick]
                                 [--out benchmarks/bench_core.json]
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import time
from pathlib import Path

from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import make_corrector
from rodcont.problems import bratu, elastica
from rodcont.runner import initial_guess

# AUTO-07p, same machine kind (../shared/anchors/auto07p.md): (fold error, wall ms) for Bratu
AUTO_BRATU = {
    (5, 2): (7.1e-4, 8),
    (5, 3): (7.8e-6, 10),
    (5, 4): (3.8e-8, 10),
    (5, 5): (3.5e-10, 11),
    (5, 7): (-1e-14, 14),
    (10, 2): (4.4e-5, 8),
    (10, 3): (5.9e-8, 13),
    (10, 4): (8.9e-11, 12.5),
    (10, 5): (-2.5e-13, 14),
    (10, 7): (-1.3e-13, 24),
    (20, 2): (2.9e-6, 15),
    (20, 3): (9.5e-10, 17),
    (20, 4): (4.3e-13, 18),
    (20, 5): (-1.3e-13, 22),
    (20, 7): (-1.3e-13, 32),
    (40, 2): (1.8e-7, 17),
    (40, 3): (1.6e-11, 24),
    (40, 4): (-1.2e-13, 29),
    (40, 5): (-1.3e-13, 53),
    (40, 7): (-1.4e-13, 60),
}
AUTO_ELASTICA_MS = {(20, 4): 43.0}  # 12 + 31 ms; (80, 7): about 200 ms


def bratu_case(ntst, ncol, corrector):
    prob = bratu.build()
    t0 = time.perf_counter()
    coll = Collocation(prob, ntst, ncol, ["lambda"])
    cont = Continuer(
        coll,
        make_corrector(corrector, 1e-8, 8),
        Settings("lambda", ds=0.1, ds_max=0.5, max_steps=100, adapt_every=3),
        prob.parameters,
    )
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    wall = time.perf_counter() - t0
    lp = [p for p in br.special if p.type == "LP"]
    err = lp[0].params["lambda"] - bratu.fold_lambda() if lp else float("nan")
    return {
        "error": err,
        "wall_s": wall,
        "build_s": build,
        "steps": cont.stats.steps,
        "newton_iterations": cont.stats.newton_iterations,
    }


def elastica_case(ntst, ncol, corrector):
    prob = elastica.build()
    t0 = time.perf_counter()
    coll = Collocation(prob, ntst, ncol, ["P", "Q"])
    cont = Continuer(
        coll,
        make_corrector(corrector, 1e-8, 8),
        Settings("P", ds=4, ds_max=4, max_steps=100, bounds={"P": (-1, 100)}, adapt_every=0),
        prob.parameters,
    )
    coll.second_derivative()  # built with the model, as `rodcont run` does when it switches
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    triv = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    t_triv = time.perf_counter() - t0
    bps = [p for p in triv.special if p.type == "BP"]
    refs = elastica.branch_points()
    bp_err = (
        max((abs(p.params["P"] - r) for p, r in zip(bps, refs, strict=False)), default=float("nan"))
        if len(bps) == 2
        else float("nan")
    )
    cont.set.bounds, cont.set.ds, cont.set.ds_max = {"P": (0, 160)}, 1.6, 1.6
    t1 = time.perf_counter()
    buck = cont.switch(bps[0])[0] if bps else None
    t_buck = time.perf_counter() - t1
    branch_err = 0.0
    if buck is not None:
        for p in buck.points[1:]:
            if p.type == "BP" or p.params["P"] < refs[0] + 1:
                continue
            ref = elastica.buckled_reference(p.params["P"])
            branch_err = max(
                branch_err, abs(abs(p.monitors["end_shortening"]) - ref["end_shortening"])
            )
    return {
        "error": bp_err,
        "branch_error": branch_err,
        "wall_s": t_triv + t_buck,
        "trivial_s": t_triv,
        "buckled_s": t_buck,
        "build_s": build,
        "steps": cont.stats.steps,
        "newton_iterations": cont.stats.newton_iterations,
        "reached_P": max(p.params["P"] for p in buck.points) if buck else float("nan"),
    }


def measure(fn, ntst, ncol, corrector, repeats):
    runs = [fn(ntst, ncol, corrector) for _ in range(repeats)]
    out = dict(runs[-1])
    for k in ("wall_s", "build_s", "trivial_s", "buckled_s"):
        if k in out:
            out[k] = statistics.median(r[k] for r in runs)
    out["repeats"] = repeats
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ipopt-repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="NTST in {10, 20}, NCOL in {4}")
    ap.add_argument(
        "--out",
        default="benchmarks/bench_core.json",
        help="JSON results; the Markdown table goes beside it (.md)",
    )
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    ntsts = [10, 20] if args.quick else [5, 10, 20, 40]
    ncols = [4] if args.quick else [2, 3, 4, 5, 7]
    results = []
    for prob, fn in (("bratu", bratu_case), ("elastica", elastica_case)):
        for corr in ("newton", "ipopt"):
            reps = args.repeats if corr == "newton" else args.ipopt_repeats
            for ntst in ntsts:
                for ncol in ncols:
                    r = measure(fn, ntst, ncol, corr, reps)
                    r.update(problem=prob, ntst=ntst, ncol=ncol, corrector=corr)
                    if prob == "bratu" and (ntst, ncol) in AUTO_BRATU:
                        r["auto_error"], r["auto_ms"] = AUTO_BRATU[(ntst, ncol)]
                    if prob == "elastica" and (ntst, ncol) in AUTO_ELASTICA_MS:
                        r["auto_ms"] = AUTO_ELASTICA_MS[(ntst, ncol)]
                    if "auto_ms" in r:
                        r["ratio_to_auto"] = r["wall_s"] * 1e3 / r["auto_ms"]
                    results.append(r)
                    print(
                        f"{prob:9s} {corr:6s} NTST={ntst:3d} NCOL={ncol} err={r['error']:+.2e}"
                        f" wall={r['wall_s'] * 1e3:8.1f} ms build={r['build_s'] * 1e3:6.1f} ms"
                        f" its={r['newton_iterations']}",
                        flush=True,
                    )
    from rodcont.results import versions

    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(
            {
                "results": results,
                "repeats": args.repeats,
                "versions": versions(),
                "note": "wall_s: continuation only (median); build_s: model + solver build",
            },
            fh,
            indent=2,
        )
    table = markdown_table(results)
    with open(str(args.out).rsplit(".", 1)[0] + ".md", "w") as fh:
        fh.write(table + "\n")
    print()
    print(table)
    return 0


def markdown_table(results) -> str:
    """Newton and IPOPT side by side, one row per (problem, NTST, NCOL)."""
    by = {(r["problem"], r["ntst"], r["ncol"], r["corrector"]): r for r in results}
    rows = [
        "| problem | NTST | NCOL | error | Newton ms | IPOPT ms | build ms | Newton its "
        "| AUTO error | AUTO ms | Newton / AUTO |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (prob, ntst, ncol, corr), r in by.items():
        if corr != "newton":
            continue
        ip = by.get((prob, ntst, ncol, "ipopt"))
        auto_err = f"{r['auto_error']:+.1e}" if "auto_error" in r else ""
        auto_ms = f"{r['auto_ms']:.0f}" if "auto_ms" in r else ""
        ratio = f"{r['ratio_to_auto']:.1f}" if "ratio_to_auto" in r else ""
        rows.append(
            f"| {prob} | {ntst} | {ncol} | {r['error']:+.1e} | {r['wall_s'] * 1e3:.1f} | "
            f"{ip['wall_s'] * 1e3:.0f} | {r['build_s'] * 1e3:.0f} | "
            f"{r['newton_iterations']} | {auto_err} | {auto_ms} | {ratio} |"
            if ip
            else ""
        )
    return "\n".join(x for x in rows if x)


if __name__ == "__main__":
    raise SystemExit(main())
