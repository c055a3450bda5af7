"""Benchmark: the self-contact scene (configs/twisted_rod_contact.yaml, f L²/K0 = 100,
ρ/L = 0.02) from n = 0 through the contact branches, beside the contact-free rod at the same
force (configs/twisted_rod_f100.yaml, buckled branch until the self-crossing stop).

Each run is the YAML runner's (``rodcont.runner.run``, no pictures): build time (problem and
discretisation of the first structure), continuation time (every branch, with the rebuilds:
the new structures' discretisations are built inside it), points, Newton iterations, and the
cost per point. Generated C evaluation is cached on disk by the problem's hash: the first run
on a machine also compiles (reported separately as ``cold``). Medians of ``--repeat`` runs;
JSON (``--json``) and a Markdown table (``--table``, also on stdout).

    python scripts/bench_contact.py [--repeat 3] [--json F.json] [--table F.md]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from rodcont.config import load
from rodcont.results import versions
from rodcont.runner import run

ROOT = Path(__file__).resolve().parent.parent
CASES = {
    "contact (f=100, rho=0.02)": ("twisted_rod_contact.yaml", []),
    "contact-free (f=100)": ("twisted_rod_f100.yaml", []),
    "contact, full Newton": ("twisted_rod_contact.yaml", ["solver.chord=false"]),
    "contact, no generated C": ("twisted_rod_contact.yaml", ["solver.compile=false"]),
}


def one_run(config: str, overrides: list[str]) -> dict:
    cfg = load(ROOT / "configs" / config, ["output.plot=false", *overrides])
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        res = run(cfg, out=out)
        wall = time.perf_counter() - t0
        summary = json.loads((Path(out) / "summary.json").read_text())
    t = res["timing"]
    return {
        "build_s": t["build_s"],
        "continuation_s": t["continuation_s"],
        "total_s": t["build_s"] + t["continuation_s"],
        "wall_s": wall,
        "points": t["steps"],
        "newton_iterations": t["newton_iterations"],
        "ms_per_point": 1e3 * t["continuation_s"] / max(t["steps"], 1),
        "transitions": [(x["type"], x["value"]) for x in summary.get("transitions", [])],
        "labels": [p["label"] for p in res["special_points"]],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "bench_contact.json"))
    ap.add_argument("--table", default=str(ROOT / "benchmarks" / "bench_contact.md"))
    args = ap.parse_args()
    out = {"versions": versions(), "repeat": args.repeat, "cases": {}}
    for name, (config, over) in CASES.items():
        runs = [one_run(config, over) for _ in range(args.repeat + 1)]
        cold, warm = runs[0], runs[1:]
        row = {
            k: statistics.median(r[k] for r in warm)
            for k in ("build_s", "continuation_s", "total_s", "wall_s", "ms_per_point")
        }
        row.update(
            {k: warm[0][k] for k in ("points", "newton_iterations", "transitions", "labels")}
        )
        row["cold_total_s"] = cold["total_s"]
        out["cases"][name] = row
    free = out["cases"]["contact-free (f=100)"]["ms_per_point"]
    lines = [
        "| case | build s | continuation s | total s | cold total s | points | Newton its "
        "| ms/point | vs contact-free |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in out["cases"].items():
        lines.append(
            f"| {name} | {r['build_s']:.2f} | {r['continuation_s']:.2f} | "
            f"{r['total_s']:.2f} | {r['cold_total_s']:.2f} | {r['points']} | "
            f"{r['newton_iterations']} | {r['ms_per_point']:.1f} | "
            f"{r['ms_per_point'] / free:.2f}x |"
        )
    c = out["cases"]["contact (f=100, rho=0.02)"]
    lines.append("")
    lines.append(
        f"Route of the contact scene: labels {' '.join(c['labels'])}; transitions "
        + ", ".join(f"{k} at n = {v:.10g}" for k, v in c["transitions"])
    )
    table = "\n".join(lines)
    print(table)
    Path(args.json).write_text(json.dumps(out, indent=1))
    Path(args.table).write_text(
        f"# Self-contact benchmark (medians of {args.repeat}, this machine)\n\n{table}\n"
    )


if __name__ == "__main__":
    main()
