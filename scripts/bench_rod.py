"""Benchmark: twisted clamped rod, straight + buckled branch at NTST = 20, NCOL = 4, beside
AUTO-07p's figures (../shared/anchors/auto07p.md: 84 + 296 steps in 106 + 513 ms, i.e. 1.26 and
1.73 ms per step, anisotropic full rod δ = 0.02, K3 = 1.5, f = 10).

Cases: the anisotropic full rod (AUTO's model), the isotropic half rod (the default scene), each
with all rod monitors and with the monitors removed (the engine alone). Medians of ``--repeat``
runs; JSON (``--json``) and a table on stdout.

    python scripts/bench_rod.py [--repeat 3] [--json bench_rod.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Event, Settings
from rodcont.correctors import make_corrector
from rodcont.results import versions
from rodcont.rod import scenes
from rodcont.rod.stability import critical_turns
from rodcont.runner import initial_guess

AUTO = {"straight_ms": 106.0, "straight_steps": 84, "buckled_ms": 513.0, "buckled_steps": 296}
F, K3 = 10.0, 1.5


def one_run(case: str, monitors: bool, compiled: bool = False) -> dict:
    rod = {"twist_stiffness": K3}
    if case == "anisotropic":
        rod["bending_stiffness_2"] = 1.02
    t0 = time.perf_counter()
    prob = scenes.twisted_rod(rod=rod, load={"tension": F})
    if not monitors:
        keep = {"mirror_distance"}  # the stop event needs it
        prob.monitors = [m for m in prob.monitors if m.name in keep]
    nc = critical_turns(F, 1.0, K3, 1.0)
    coll = Collocation(prob, 20, 4, ["turns"] + prob.free, compiled=compiled)
    bp_test = "subspace" if case == "anisotropic" else "determinant"
    st = Settings("turns", ds=0.5, ds_max=0.5, max_steps=100, bounds={"turns": (-1, nc + 0.1)},
                  bp_test=bp_test)
    cont = Continuer(coll, make_corrector("newton", 1e-8, 8), st, prob.parameters)
    coll.second_derivative()  # built with the model, as `rodcont run` does when it switches
    build = time.perf_counter() - t0
    t1 = time.perf_counter()
    straight = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    t2 = time.perf_counter()
    bp = [p for p in straight.special if p.type == "BP"][0]
    cont.set.bounds = {"turns": (-5.0, 10.0)}
    cont.set.max_steps, cont.set.ds, cont.set.ds_max = 400, 0.1, 0.5
    cont.set.bp_test = "determinant"
    cont.set.events = [Event("mirror_distance", 0.0, stop=True)]
    buckled = cont.switch(bp)[0]
    t3 = time.perf_counter()
    return {"build_s": build, "straight_s": t2 - t1, "buckled_s": t3 - t2,
            "straight_points": len(straight.points), "buckled_points": len(buckled.points),
            "bps": sum(p.type == "BP" for p in straight.special),
            "folds": sum(p.type == "LP" for p in buckled.special),
            "stop": buckled.stop_reason}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default="benchmarks/bench_rod.json")
    args = ap.parse_args()
    rows = []
    for case in ("anisotropic", "isotropic_half"):
        for mon in (True, False):
            runs = [one_run(case, mon) for _ in range(args.repeat)]
            med = {k: statistics.median(r[k] for r in runs) for k in
                   ("build_s", "straight_s", "buckled_s")}
            r0 = runs[0]
            row = {"case": case, "monitors": mon, **med,
                   **{k: r0[k] for k in ("straight_points", "buckled_points", "bps", "folds",
                                         "stop")}}
            row["straight_ms_per_point"] = 1e3 * med["straight_s"] / r0["straight_points"]
            row["buckled_ms_per_point"] = 1e3 * med["buckled_s"] / r0["buckled_points"]
            row["ratio_per_point_vs_auto"] = (
                (med["straight_s"] + med["buckled_s"]) * 1e3
                / (r0["straight_points"] + r0["buckled_points"])
                / ((AUTO["straight_ms"] + AUTO["buckled_ms"])
                   / (AUTO["straight_steps"] + AUTO["buckled_steps"])))
            row["ratio_whole_run_vs_auto"] = (
                (med["straight_s"] + med["buckled_s"]) * 1e3
                / (AUTO["straight_ms"] + AUTO["buckled_ms"]))
            rows.append(row)
    auto_pp = (AUTO["straight_ms"] / AUTO["straight_steps"], AUTO["buckled_ms"]
               / AUTO["buckled_steps"])
    print(f"AUTO-07p 20x4: straight {auto_pp[0]:.2f} ms/step, buckled {auto_pp[1]:.2f} ms/step, "
          f"whole run {AUTO['straight_ms'] + AUTO['buckled_ms']:.0f} ms for "
          f"{AUTO['straight_steps'] + AUTO['buckled_steps']} steps")
    hdr = (f"{'case':16} {'monitors':8} {'pts':>9} {'BP':>3} {'LP':>3} {'straight ms/pt':>15} "
           f"{'buckled ms/pt':>14} {'run s':>7} {'x AUTO/pt':>10} {'x AUTO run':>10}")
    print(hdr)
    for r in rows:
        print(f"{r['case']:16} {str(r['monitors']):8} "
              f"{r['straight_points']:>4}+{r['buckled_points']:<4} {r['bps']:>3} {r['folds']:>3} "
              f"{r['straight_ms_per_point']:>15.2f} {r['buckled_ms_per_point']:>14.2f} "
              f"{r['build_s'] + r['straight_s'] + r['buckled_s']:>7.2f} "
              f"{r['ratio_per_point_vs_auto']:>10.2f} {r['ratio_whole_run_vs_auto']:>10.2f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump({"auto07p": AUTO, "rows": rows, "versions": versions(),
                       "repeat": args.repeat}, fh, indent=2)


if __name__ == "__main__":
    main()
