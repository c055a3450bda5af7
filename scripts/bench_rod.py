"""Benchmark: twisted clamped rod, straight + buckled branch at NTST = 20, NCOL = 4, beside
AUTO-07p's figures (../shared/anchors/auto07p.md: 84 + 296 steps in 106 + 513 ms, i.e. 1.26 and
1.73 ms per step, anisotropic full rod δ = 0.02, K3 = 1.5, f = 10).

Cases: the anisotropic full rod (AUTO's model) and the isotropic half rod (the default scene),
each with all rod monitors and with only the stop event's (the mirror distance), evaluated by
generated C (``solver.compile``, the YAML runs' default) and by CasADi's virtual machine, with
the chord corrector (``solver.chord``, the default). Three more rows take steps sized so that
the anisotropic run has AUTO's number of points: stop event only, all monitors, and full
Newton (``solver.chord: false``). Medians of ``--repeat`` runs; JSON (``--json``) and a
Markdown table (``--table``, also on stdout).

    python scripts/bench_rod.py [--repeat 3] [--json F.json] [--table F.md]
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
DEFAULT_STEPS = {"straight": 0.5, "buckled": 0.5}  # ds_max of the two branches
# ds_max giving AUTO's point counts on the anisotropic rod (by trial: 84 + 295…299 points)
AUTO_COUNT_STEPS = {"straight": 0.145, "buckled": 0.299}


def one_run(
    case: str, monitors: bool, compiled: bool = False, steps=None, chord: bool = True
) -> dict:
    steps = steps or DEFAULT_STEPS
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
    ds = steps["straight"]
    st = Settings(
        "turns",
        ds=ds,
        ds_max=ds,
        max_steps=200,
        bounds={"turns": (-1, nc + 0.1)},
        bp_test=bp_test,
        chord=chord,
    )
    cont = Continuer(coll, make_corrector("newton", 1e-8, 8), st, prob.parameters)
    coll.second_derivative()  # built with the model, as `rodcont run` does when it switches
    build = time.perf_counter() - t0
    t1 = time.perf_counter()
    straight = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    t2 = time.perf_counter()
    bp = [p for p in straight.special if p.type == "BP"][0]
    cont.set.bounds = {"turns": (-5.0, 10.0)}
    cont.set.max_steps, cont.set.ds, cont.set.ds_max = 600, 0.1, steps["buckled"]
    cont.set.bp_test = "determinant"
    cont.set.events = [Event("mirror_distance", 0.0, stop=True)]
    buckled = cont.switch(bp)[0]
    t3 = time.perf_counter()
    return {
        "build_s": build,
        "straight_s": t2 - t1,
        "buckled_s": t3 - t2,
        "straight_points": len(straight.points),
        "buckled_points": len(buckled.points),
        "bps": sum(p.type == "BP" for p in straight.special),
        "folds": sum(p.type == "LP" for p in buckled.special),
        "stop": buckled.stop_reason,
        "compiled": coll.compiled,
        "chord": chord,
        "newton_iterations": cont.stats.newton_iterations,
    }


def row_of(
    case: str,
    monitors: bool,
    compiled: bool,
    repeat: int,
    steps=None,
    label: str = "",
    chord: bool = True,
) -> dict:
    runs = [one_run(case, monitors, compiled, steps, chord) for _ in range(repeat)]
    med = {k: statistics.median(r[k] for r in runs) for k in ("build_s", "straight_s", "buckled_s")}
    r0 = runs[0]
    row = {
        "case": case,
        "monitors": monitors,
        "compiled": r0["compiled"],
        "chord": chord,
        "steps": label or "default",
        **med,
        **{
            k: r0[k]
            for k in (
                "straight_points",
                "buckled_points",
                "bps",
                "folds",
                "stop",
                "newton_iterations",
            )
        },
    }
    n = r0["straight_points"] + r0["buckled_points"]
    run_ms = (med["straight_s"] + med["buckled_s"]) * 1e3
    auto_ms = AUTO["straight_ms"] + AUTO["buckled_ms"]
    row["straight_ms_per_point"] = 1e3 * med["straight_s"] / r0["straight_points"]
    row["buckled_ms_per_point"] = 1e3 * med["buckled_s"] / r0["buckled_points"]
    row["ratio_per_point_vs_auto"] = (
        run_ms / n / (auto_ms / (AUTO["straight_steps"] + AUTO["buckled_steps"]))
    )
    row["ratio_whole_run_vs_auto"] = run_ms / auto_ms
    return row


def table(rows: list[dict]) -> str:
    auto_pp = (
        AUTO["straight_ms"] / AUTO["straight_steps"],
        AUTO["buckled_ms"] / AUTO["buckled_steps"],
    )
    out = [
        f"AUTO-07p 20x4: straight {auto_pp[0]:.2f} ms/step, buckled {auto_pp[1]:.2f} ms/step, "
        f"whole run {AUTO['straight_ms'] + AUTO['buckled_ms']:.0f} ms for "
        f"{AUTO['straight_steps'] + AUTO['buckled_steps']} steps",
        "",
        "| case | monitors | evaluation | corrector | steps | points | BP | LP | "
        "straight ms/pt | buckled ms/pt | x AUTO per point | x AUTO whole run |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['case']} | {'all' if r['monitors'] else 'stop event only'} | "
            f"{'compiled' if r['compiled'] else 'virtual machine'} | "
            f"{'chord' if r['chord'] else 'Newton'} | {r['steps']} | "
            f"{r['straight_points']}+{r['buckled_points']} | {r['bps']} | {r['folds']} | "
            f"{r['straight_ms_per_point']:.2f} | {r['buckled_ms_per_point']:.2f} | "
            f"{r['ratio_per_point_vs_auto']:.2f} | {r['ratio_whole_run_vs_auto']:.2f} |"
        )
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default="benchmarks/bench_rod.json")
    ap.add_argument("--table", default="benchmarks/bench_rod.md")
    args = ap.parse_args()
    rows = [
        row_of(case, mon, comp, args.repeat)
        for case in ("anisotropic", "isotropic_half")
        for mon in (True, False)
        for comp in (True, False)
    ]
    for mon in (False, True):
        rows.append(
            row_of("anisotropic", mon, True, args.repeat, AUTO_COUNT_STEPS, "AUTO's point count")
        )
    rows.append(
        row_of(
            "anisotropic",
            False,
            True,
            args.repeat,
            AUTO_COUNT_STEPS,
            "AUTO's point count",
            chord=False,
        )
    )
    text = table(rows)
    print(text)
    for path, content in (
        (
            args.json,
            json.dumps(
                {
                    "auto07p": AUTO,
                    "rows": rows,
                    "versions": versions(),
                    "repeat": args.repeat,
                    "steps": {"default": DEFAULT_STEPS, "auto_count": AUTO_COUNT_STEPS},
                },
                indent=2,
            ),
        ),
        (args.table, text),
    ):
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            Path(path).write_text(content)


if __name__ == "__main__":
    main()
