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
each, and so is what two processes can gain over one at that moment (:func:`ceiling`: two
pure-Python loops at once, 2.0× on two idle cores); on a shared machine the speed-ups are
indicative. The runs' special points are compared
between the four ways (they must agree).

    python scripts/bench_sweep.py [--forces 0.25,1.1,2.95] [--samples 2] [--json F.json]
                                  [--table F.md]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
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


def _burn(n: int = 5_000_000) -> float:
    t0 = time.perf_counter()
    s = 0
    for i in range(n):
        s += i
    return time.perf_counter() - t0


def ceiling() -> float:
    """What two processes can gain over one on this machine now: the throughput ratio of two
    pure-Python loops run at once against one after the other (2.0 on two idle cores; other
    sessions' load lowers it)."""
    import multiprocessing

    serial = _burn() + _burn()
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_burn, [1000, 1000])  # started before the clock
        t0 = time.perf_counter()
        pool.map(_burn, [5_000_000] * 2)
        both = time.perf_counter() - t0
    return serial / both


def _timed(name: str, fn, results: dict) -> None:
    before, cpu = _load(), _cpu()
    wall = fn()
    results[name] = {
        "wall_s": wall,
        "cpu_s": _cpu() - cpu,
        "load_before": before,
        "load_after": _load(),
    }
    print(f"{name}: {wall:.1f} s (load {before} -> {results[name]['load_after']})", flush=True)


def _special(folder: Path) -> dict[str, list]:
    """Run name -> [(label, turns, extension)] of every run of a sweep (or single-run) folder."""
    out = {}
    for s in sorted(folder.glob("*/summary.json")):
        d = json.loads(s.read_text())
        out[s.parent.name] = [
            (p["label"], p["parameters"]["turns"], p["monitors"].get("extension"))
            for p in d["special_points"]
        ]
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
    ap.add_argument(
        "--samples",
        type=int,
        default=2,
        help="rounds of the four ways (interleaved: the load drifts)",
    )
    args = ap.parse_args()
    forces = args.forces.split(",")
    work = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    sets = [a for s in SETS for a in ("--set", s)]
    grid = ["--grid", f"load.tension={','.join(forces)}"]
    print(f"{len(forces)} forces, {os.cpu_count()} cores, load {_load()}", flush=True)
    _cli("run", str(CONFIG), "--out", str(work / "warm"), *sets)  # compiled model cached
    samples = [_sample(work / f"s{i}", forces, grid, sets) for i in range(args.samples)]
    ways = [w for w in samples[0] if w != "machine"]
    summary = {}
    for w in ways:
        speed = [s["single"]["wall_s"] / s[w]["wall_s"] for s in samples]
        summary[w] = {
            "wall_s": [s[w]["wall_s"] for s in samples],
            "speedup_vs_single": speed,
            "median_speedup": statistics.median(speed),
        }
    if "dask_2" in ways:
        summary["dask_2"]["overhead_vs_local_2"] = [
            s["dask_2"]["wall_s"] / s["local_2"]["wall_s"] - 1 for s in samples
        ]
    per_run = {}
    for f in forces:
        sm = json.loads((work / "s0" / "single" / f"tension={f}" / "summary.json").read_text())
        per_run[f] = {k: sm["timing"][k] for k in ("build_s", "continuation_s", "steps")}
    doc = {
        "config": str(CONFIG.relative_to(ROOT)),
        "forces_pN": forces,
        "sets": SETS,
        "cores": os.cpu_count(),
        "uptime": subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip(),
        "summary": summary,
        "samples": samples,
        "single_runs": per_run,
        "versions": {"python": sys.version.split()[0]},
    }
    Path(args.json).write_text(json.dumps(doc, indent=2))
    rows = [
        "| way | sample | wall time (s) | CPU (s) | speed-up vs the single runs | load "
        "before → after | special points vs single |",
        "|---|---|---|---|---|---|---|",
    ]
    for w in ways:
        for i, s in enumerate(samples):
            r = s[w]
            diff = r.get("max_special_point_difference")
            cpu = "—" if w.startswith("dask") else f"{r['cpu_s']:.1f}"
            rows.append(
                f"| {w} | {i + 1} | {r['wall_s']:.1f} | {cpu} | "
                f"{summary[w]['speedup_vs_single'][i]:.2f}× | {r['load_before']} → "
                f"{r['load_after']} | " + ("—" if diff is None else f"{diff:.1e}") + " |"
            )
    rows += [
        "",
        "| sample | two busy processes at once, throughput over one (before → after) |",
        "|---|---|",
    ] + [
        f"| {i + 1} | {s['machine']['two_process_ratio_before']:.2f}× → "
        f"{s['machine']['two_process_ratio_after']:.2f}× |"
        for i, s in enumerate(samples)
    ]
    text = (
        f"Force sweep, {CONFIG.name}, {len(forces)} forces ({', '.join(forces)} pN), "
        f"{os.cpu_count()} cores, {len(samples)} interleaved samples; `{doc['uptime']}` at "
        "the end.\n\n"
        + "\n".join(rows)
        + "\n\nMedian speed-up vs the single runs: "
        + ", ".join(f"{w} {summary[w]['median_speedup']:.2f}×" for w in ways if w != "single")
    )
    if "dask_2" in ways:
        text += (
            "; Dask cluster over local_2: "
            + ", ".join(f"{100 * o:+.0f} %" for o in summary["dask_2"]["overhead_vs_local_2"])
            + "; cluster start-up (not in its rows): "
            + ", ".join(f"{s['dask_2']['cluster_startup_s']:.1f} s" for s in samples)
        )
    Path(args.table).write_text(text + ".\n")
    print(text)
    shutil.rmtree(work, ignore_errors=True)


def _sample(work: Path, forces: list[str], grid: list[str], sets: list[str]) -> dict:
    """One round of the four ways; their special points compared with the single runs'."""
    results: dict = {"machine": {"two_process_ratio_before": ceiling()}}

    def single() -> float:
        return sum(
            _cli(
                "run",
                str(CONFIG),
                "--out",
                str(work / "single" / f"tension={f}"),
                "--set",
                f"load.tension={f}",
                *sets,
            )
            for f in forces
        )

    _timed("single", single, results)
    for n in (1, 2):
        _timed(
            f"local_{n}",
            lambda n=n: _cli(
                "sweep",
                str(CONFIG),
                *grid,
                *sets,
                "--out",
                str(work / f"local_{n}"),
                "--workers",
                str(n),
            ),
            results,
        )
    try:
        from distributed import LocalCluster
    except ImportError:
        print('dask not installed: pip install "rodcont[dask]"; no cluster row')
    else:
        t0 = time.perf_counter()
        with LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster:
            startup = time.perf_counter() - t0
            _timed(
                "dask_2",
                lambda: _cli(
                    "sweep",
                    str(CONFIG),
                    *grid,
                    *sets,
                    "--out",
                    str(work / "dask_2"),
                    "--scheduler",
                    cluster.scheduler_address,
                ),
                results,
            )
            results["dask_2"]["cluster_startup_s"] = startup
    results["machine"]["two_process_ratio_after"] = ceiling()
    print(
        f"two busy processes at once: {results['machine']['two_process_ratio_before']:.2f}x "
        f"-> {results['machine']['two_process_ratio_after']:.2f}x of one",
        flush=True,
    )
    ref = _special(work / "single")
    for name in results:
        if name not in ("single", "machine"):
            results[name]["max_special_point_difference"] = _max_diff(ref, _special(work / name))
    return results


if __name__ == "__main__":
    main()
