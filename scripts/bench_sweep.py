"""Benchmark: a force sweep of the DNA-like rod scene, by hand and by ``rodcont sweep``.

The grid: ``configs/twisted_rod_dna.yaml`` (300 nm rod, K3/K0 = 1.9, NTST 40) at the nine
forces of Table 1 of the seed paper (0.25 … 2.95 pN), straight branch up to n = 6.5 turns (past
the first branch point at every force) and the buckled branch to self-contact. Timed, each as
the wall time of the command a user types:

* ``single``: the nine ``rodcont -q run`` one after the other (their sum);
* ``local_1``, ``local_2``: ``rodcont -q sweep --workers 1`` / ``2``;
* ``dask_2``: ``rodcont -q sweep --scheduler`` on a local Dask cluster of two one-thread
  worker processes (started before the clock, its start-up reported apart).

CPU time of the local ways is that of their processes (the Dask workers' is not counted: they
outlive the command). The compiled model is built once before any timing
(``$RODCONT_CACHE``). The machine's load (``/proc/loadavg``) is recorded before and after
each; on a shared machine the speed-ups are indicative. The runs' special points are compared
between the four ways (they must agree).

    python scripts/bench_sweep.py [--forces 0.25,1.1,2.95] [--json F.json] [--table F.md]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "twisted_rod_dna.yaml"
TABLE1_PN = [0.25, 0.33, 0.44, 0.57, 0.74, 1.1, 1.31, 2.2, 2.95]
SETS = ["continuation.bounds={turns: [-1.0, 6.5]}", "output.plot=false"]


def _load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def _cli(*args: str) -> float:
    cmd = [sys.executable, "-m", "rodcont.cli", "-q", *args]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=False, cwd=ROOT)
    return time.perf_counter() - t0


def _cpu() -> float:
    """CPU seconds of the finished child processes (and theirs): the local ways' work."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(name: str, fn, results: dict) -> None:
    before, cpu = _load(), _cpu()
    wall = fn()
    results[name] = {"wall_s": wall, "cpu_s": _cpu() - cpu, "load_before": before,
                     "load_after": _load()}
    print(f"{name}: {wall:.1f} s (load {before} -> {results[name]['load_after']})", flush=True)


def _special(folder: Path) -> dict[str, list]:
    """Run name -> [(label, turns, extension)] of every run of a sweep (or single-run) folder."""
    out = {}
    for s in sorted(folder.glob("*/summary.json")):
        d = json.loads(s.read_text())
        out[s.parent.name] = [(p["label"], p["parameters"]["turns"],
                               p["monitors"].get("extension")) for p in d["special_points"]]
    return out


def _max_diff(a: dict, b: dict) -> float:
    if a.keys() != b.keys():
        return float("inf")
    worst = 0.0
    for k in a:
        if [x[0] for x in a[k]] != [x[0] for x in b[k]]:
            return float("inf")
        for x, y in zip(a[k], b[k], strict=True):
            worst = max(worst, abs(x[1] - y[1]), abs((x[2] or 0) - (y[2] or 0)))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--forces", default=",".join(map(str, TABLE1_PN)))
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "bench_sweep.json"))
    ap.add_argument("--table", default=str(ROOT / "benchmarks" / "bench_sweep.md"))
    args = ap.parse_args()
    forces = args.forces.split(",")
    work = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    sets = [a for s in SETS for a in ("--set", s)]
    grid = ["--grid", f"load.tension={','.join(forces)}"]
    results: dict = {}
    print(f"{len(forces)} forces, {os.cpu_count()} cores, load {_load()}", flush=True)
    _cli("run", str(CONFIG), "--out", str(work / "warm"), *sets)  # compiled model cached

    def single() -> float:
        return sum(_cli("run", str(CONFIG), "--out", str(work / "single" / f"tension={f}"),
                        "--set", f"load.tension={f}", *sets) for f in forces)

    _timed("single", single, results)
    for n in (1, 2):
        _timed(f"local_{n}", lambda n=n: _cli("sweep", str(CONFIG), *grid, *sets, "--out",
                                               str(work / f"local_{n}"), "--workers", str(n)),
               results)
    try:
        from distributed import LocalCluster
    except ImportError:
        print("dask not installed: pip install \"rodcont[dask]\"; no cluster row")
    else:
        t0 = time.perf_counter()
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster:
            startup = time.perf_counter() - t0
            _timed("dask_2", lambda: _cli("sweep", str(CONFIG), *grid, *sets, "--out",
                                          str(work / "dask_2"), "--scheduler",
                                          cluster.scheduler_address), results)
            results["dask_2"]["cluster_startup_s"] = startup
    ref = _special(work / "single")
    for name in results:
        if name != "single":
            results[name]["max_special_point_difference"] = _max_diff(ref, _special(work / name))
    one = results["single"]["wall_s"]
    for r in results.values():
        r["speedup_vs_single"] = one / r["wall_s"]
    if "dask_2" in results:
        results["dask_2"]["overhead_vs_local_2"] = \
            results["dask_2"]["wall_s"] / results["local_2"]["wall_s"] - 1
    per_run = {}
    for f in forces:
        s = json.loads((work / "single" / f"tension={f}" / "summary.json").read_text())
        per_run[f] = {k: s["timing"][k] for k in ("build_s", "continuation_s", "steps")}
    doc = {"config": str(CONFIG.relative_to(ROOT)), "forces_pN": forces, "sets": SETS,
           "cores": os.cpu_count(), "uptime": subprocess.run(["uptime"], capture_output=True,
                                                             text=True).stdout.strip(),
           "results": results, "single_runs": per_run,
           "versions": {"python": sys.version.split()[0]}}
    Path(args.json).write_text(json.dumps(doc, indent=2))
    rows = ["| way | wall time (s) | CPU (s) | speed-up vs the single runs | load before → after "
            "| special points vs single |", "|---|---|---|---|---|---|"]
    for name, r in results.items():
        diff = r.get("max_special_point_difference")
        cpu = "—" if name.startswith("dask") else f"{r['cpu_s']:.1f}"
        rows.append(f"| {name} | {r['wall_s']:.1f} | {cpu} | {r['speedup_vs_single']:.2f}× | "
                    f"{r['load_before']} → {r['load_after']} | "
                    + ("—" if diff is None else f"{diff:.1e}") + " |")
    text = (f"Force sweep, {CONFIG.name}, {len(forces)} forces ({', '.join(forces)} pN), "
            f"{os.cpu_count()} cores; `{doc['uptime']}` at the end.\n\n" + "\n".join(rows))
    if "dask_2" in results:
        text += (f"\n\nDask cluster start-up (not in its row): "
                 f"{results['dask_2']['cluster_startup_s']:.1f} s; cluster over local_2: "
                 f"{100 * results['dask_2']['overhead_vs_local_2']:+.0f} %.")
    Path(args.table).write_text(text + "\n")
    print(text)
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
