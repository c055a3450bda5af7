"""Sweeps (``rodcont sweep``): planning and bad grids, local and Dask runs, resume, Ctrl-C,
progress lines, and the continuation in tension that replaces reruns at fixed n."""

import concurrent.futures
import csv
import io
import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from rodcont import config, runner
from rodcont.cli import main
from rodcont.problems import bratu
from rodcont.progress import LiveLine, RunProgress, SweepProgress
from rodcont.sweep import finished, parse_grid, plan, run_sweep, split_values

ROOT = Path(__file__).resolve().parents[1]
BRATU = textwrap.dedent("""
    problem: bratu
    parameters: {lambda: 0.0}
    continuation:
      parameter: lambda
      ds: 0.1
      ds_max: 0.5
      max_steps: 40
      events: [{monitor: u_max, value: 1.0}]
    discretization: {ntst: 10, ncol: 4}
    output: {plot_y: u_max, plot: false}
""")
# ntst: LP1 of Bratu against its closed form; lambda 5 is past the fold (no solution: the
# start fails)
GRID = ["parameters.lambda=0.0,5.0", "discretization.ntst=6,10"]


@pytest.fixture(scope="module")
def bratu_cfg(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "bratu.yaml"
    p.write_text(BRATU)
    return p


@pytest.fixture(scope="module")
def local_sweep(bratu_cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    jobs = run_sweep(plan(bratu_cfg, GRID, [], out), out, workers=2)
    return out, jobs


def test_grid_values_split_and_typed_as_set_values():
    assert split_values("[0, 1],[0,2], 'a,b'") == ["[0, 1]", "[0,2]", "'a,b'"]
    grid = parse_grid(["load.tension=1,10.5", "solver.corrector=newton,ipopt"])
    assert grid == {"load.tension": ["1", "10.5"], "solver.corrector": ["newton", "ipopt"]}
    assert [config.parse_override(f"load.tension={v}")[1] for v in grid["load.tension"]] == [
        1,
        10.5,
    ]


@pytest.mark.parametrize(
    "grid,needle",
    [
        ("discretization.ntsx=5,6", "--grid discretization.ntsx=5: unknown key"),
        ("discretization.ntst=", "--grid discretization.ntst: empty"),
        ("discretization.ntst=5,,6", "--grid discretization.ntst: empty"),
        (
            "discretization.ntst=5,ten",
            "--grid discretization.ntst=ten: discretization.ntst: expected int",
        ),
        ("discretization.ntst=5,5", "--grid discretization.ntst: value '5' given twice"),
        ("parameters.lam=1,2", "--grid parameters.lam=1: parameters.lam: not a parameter"),
        ("continuation.parameter=lambda,mu", "--grid continuation.parameter=mu"),
        ("continuation.ds_min=0.01,1.0", "--grid continuation.ds_min=1.0: continuation.ds_min"),
        ("nogrid", "--grid expects KEY=V1,V2"),
        (
            "continuation.restart=no/such/A.npz,B.npz",
            "--grid continuation.restart=no/such/A.npz: continuation.restart: file not found",
        ),
    ],
)
def test_bad_grid_fails_before_anything_runs(bratu_cfg, tmp_path, capsys, grid, needle):
    out = tmp_path / "never"
    assert main(["sweep", str(bratu_cfg), "--grid", grid, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err, err
    assert not out.exists()


def test_grid_key_also_set_and_bad_combinations_are_errors(bratu_cfg, tmp_path, capsys):
    assert (
        main(
            [
                "sweep",
                str(bratu_cfg),
                "--grid",
                "discretization.ntst=5,6",
                "--set",
                "discretization.ntst=7",
                "--out",
                str(tmp_path / "x"),
            ]
        )
        == 2
    )
    assert "--grid discretization.ntst: also given with --set" in capsys.readouterr().err
    # each value runs alone; one pair does not (ds_min > ds_max)
    assert (
        main(
            [
                "sweep",
                str(bratu_cfg),
                "--grid",
                "continuation.ds_min=0.01,0.2",
                "--grid",
                "continuation.ds_max=0.1,0.5",
                "--out",
                str(tmp_path / "x"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "--grid continuation.ds_min=0.2, continuation.ds_max=0.1: continuation.ds_min" in err
    assert not (tmp_path / "x").exists()


def test_local_sweep_runs_every_combination(local_sweep):
    out, jobs = local_sweep
    doc = json.loads((out / "sweep.json").read_text())
    runs = {json.dumps(r["settings"], sort_keys=True): r for r in doc["runs"]}
    assert len(runs) == 4 and doc["backend"] == "local"
    for ntst in (6, 10):
        ok = runs[
            json.dumps({"discretization.ntst": ntst, "parameters.lambda": 0.0}, sort_keys=True)
        ]
        assert ok["status"] == "ok" and ok["error"] is None
        assert {"build_s", "continuation_s", "wall_s"} <= set(ok["timing"])
        lp = [p for p in ok["special_points"] if p["type"] == "LP"][0]
        # closed-form fold; measured error 9.1e-9 at ntst 6, 9.5e-11 at ntst 10 (the
        # grid's ntst reached the run)
        assert abs(lp["parameters"]["lambda"] - bratu.fold_lambda()) < {6: 1e-7, 10: 1e-9}[ntst]
        summary = json.loads((Path(ok["dir"]) / "summary.json").read_text())
        assert summary["finished"] and summary["special_points"] == ok["special_points"]
        assert summary["config"]["discretization"]["ntst"] == ntst
        # the failing runs did not stop this one: a past-the-fold start fails on its own
        bad = runs[
            json.dumps({"discretization.ntst": ntst, "parameters.lambda": 5.0}, sort_keys=True)
        ]
        assert bad["status"] == "failed"
        assert bad["error"].startswith("ContinuationError: starting point does not converge")
        assert "\n" not in bad["error"]
        assert "Traceback" in (Path(bad["dir"]) / "run.log").read_text()
    with open(out / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    ok_points = [(r, p) for r in doc["runs"] if r["status"] == "ok" for p in r["special_points"]]
    assert len(rows) == len(ok_points)
    for row, (r, p) in zip(rows, ok_points, strict=True):
        assert int(row["discretization.ntst"]) == r["settings"]["discretization.ntst"]
        assert row["label"] == p["label"]
        assert float(row["lambda"]) == p["parameters"]["lambda"]
        assert float(row["u_max"]) == p["monitors"]["u_max"]
    assert (out / "sweep_u_max_vs_lambda.png").stat().st_size > 10_000


def test_resume_skips_finished_runs(bratu_cfg, local_sweep, caplog):
    out, jobs = local_sweep
    stamps = {j.name: (j.out / "summary.json").stat().st_mtime_ns for j in jobs}
    with caplog.at_level(logging.INFO, logger="rodcont"):
        again = run_sweep(
            plan(bratu_cfg, GRID, [], out), out, workers=1, progress=SweepProgress(None)
        )
    lines = [r.getMessage() for r in caplog.records if r.name == "rodcont.progress"]
    # plain log lines: the resumed runs count as done from the start
    assert lines[0].startswith("sweep: 2/4 done, 1 running, 0 failed, 0:")
    assert lines[-1].startswith("sweep: 4/4 done, 0 running, 2 failed, 0:")
    for j in again:
        same = (j.out / "summary.json").stat().st_mtime_ns == stamps[j.name]
        if j.settings["parameters.lambda"] == 0.0:
            assert j.result["status"] == "ok" and j.result["resumed"] and same
        else:  # failed runs are run again
            assert j.result["status"] == "failed" and not same


def test_dask_cluster_gives_the_local_results(bratu_cfg, local_sweep, tmp_path):
    distributed = pytest.importorskip("distributed")
    _, local = local_sweep
    out = tmp_path / "dask"
    grid = ["discretization.ntst=6,10"]
    import dask

    # bounded in time: connections time out, the sweep is given 120 s, the cluster (scheduler
    # here, two worker processes) is closed whatever happens
    with (
        dask.config.set({"distributed.comm.timeouts.connect": "20s"}),
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
    ):
        args = [
            "sweep",
            str(bratu_cfg),
            "--grid",
            grid[0],
            "--out",
            str(out),
            "--scheduler",
            cluster.scheduler_address,
        ]
        ex = concurrent.futures.ThreadPoolExecutor(1)
        try:
            assert ex.submit(main, args).result(timeout=120) == 0
        finally:
            ex.shutdown(wait=False)
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["backend"].startswith("dask tcp://127.0.0.1")
    ref = {
        j.settings["discretization.ntst"]: j.result
        for j in local
        if j.settings["parameters.lambda"] == 0.0
    }
    assert len({r["timing"]["pid"] for r in doc["runs"]} - {os.getpid()}) >= 1
    for r in doc["runs"]:
        mine, theirs = r["special_points"], ref[r["settings"]["discretization.ntst"]]
        assert r["status"] == "ok"
        assert [p["label"] for p in mine] == [p["label"] for p in theirs["special_points"]]
        for a, b in zip(mine, theirs["special_points"], strict=True):
            assert abs(a["parameters"]["lambda"] - b["parameters"]["lambda"]) < 1e-12


def test_ctrl_c_keeps_finished_runs_and_stops_the_workers(bratu_cfg, tmp_path):
    out = tmp_path / "cc"
    # two workers, three runs: the short one finishes, the two long ones are running when
    # Ctrl-C comes (sent to the process group, as a terminal does); before the fix a worker
    # that had been stopped took the queued run next and the sweep waited for it
    cmd = [
        sys.executable,
        "-m",
        "rodcont.cli",
        "sweep",
        str(bratu_cfg),
        "--grid",
        "continuation.max_steps=20,100000,100001",
        "--set",
        "continuation.ds_max=0.001",
        "--set",
        "continuation.events=[]",
        "--out",
        str(out),
        "--workers",
        "2",
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
    )
    try:
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 60:
            csvs = [out / f"max_steps={n}" / "branch_1.csv" for n in (100000, 100001)]
            if all(f.is_file() and f.stat().st_size > 2000 for f in csvs):
                break
            time.sleep(0.1)
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130, err
    assert "Traceback" not in err, err
    doc = json.loads((out / "sweep.json").read_text())
    status = {r["settings"]["continuation.max_steps"]: r for r in doc["runs"]}
    assert status[20]["status"] == "ok"
    assert finished(out / "max_steps=20") is not None
    for n in (100000, 100001):
        assert status[n]["status"] == "interrupted"
        stopped = json.loads((out / f"max_steps={n}" / "summary.json").read_text())
        assert not stopped["finished"]  # a re-run runs it again
        assert stopped["branches"][0]["stop_reason"].startswith("interrupted")
    t0 = time.perf_counter()
    pids = [
        int(x)
        for x in subprocess.run(
            ["pgrep", "-s", str(p.pid)], capture_output=True, text=True
        ).stdout.split()
    ]
    while pids and time.perf_counter() - t0 < 10:
        pids = [q for q in pids if not _gone(q)]
        time.sleep(0.1)
    assert not pids  # no worker left behind


def _gone(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] == "Z"  # a zombie has exited too


@pytest.mark.slow  # two pools of spawned workers: ~5 s, 11 s on a loaded machine
def test_a_crashing_worker_fails_its_run_only(tmp_path):
    """A run that kills its worker process (as a crash in compiled code would) breaks the
    process pool; the queued run after it still runs, in a new pool."""
    user = tmp_path / "crashy.py"
    user.write_text(
        textwrap.dedent("""
        import os
        from rodcont.problems import bratu

        def make(mode="ok"):
            if mode == "crash":
                os._exit(3)
            return bratu.build()
    """)
    )
    cfg = tmp_path / "c.yaml"
    cfg.write_text(BRATU.replace("problem: bratu", f"problem: {user}:make"))
    out = tmp_path / "crash"
    # planning builds every run's problem in this process: the crash is put into the planned
    # config of the middle run, so that it happens in the worker only
    jobs = plan(cfg, ["problem_options.mode=ok,crash_later,ok_too"], [], out)
    jobs[1].cfg["problem_options"]["mode"] = "crash"
    run_sweep(jobs, out, workers=1)
    status = {j.settings["problem_options.mode"]: j.result for j in jobs}
    assert status["crash_later"]["status"] == "failed"
    assert "worker process died" in status["crash_later"]["error"]
    assert status["ok"]["status"] == "ok" and status["ok_too"]["status"] == "ok"


def _rod_cfg(**sets) -> dict:
    over = [
        "discretization.ntst=10",
        "output.plot=false",
        "continuation.events=[{monitor: mirror_distance, value: 0.0, stop: true}, "
        "{monitor: turns, value: 0.9}]",
    ] + [f"{k}={v}" for k, v in sets.items()]
    return config.load(ROOT / "configs" / "twisted_rod.yaml", over)


def test_progress_one_line_per_branch_on_a_terminal(tmp_path):
    term = io.StringIO()
    runner.run(_rod_cfg(), tmp_path / "r", RunProgress(LiveLine(term), "extension"))
    kept = [seg.rsplit("\r\033[K", 1)[-1] for seg in term.getvalue().split("\n")[:-1]]
    assert len(kept) == 2  # one finished line per branch, in place while it grows
    assert kept[0].startswith("branch 1: ") and "[EP1 UZ1 BP1 EP2]" in kept[0]
    assert kept[1].startswith("branch 2 (from BP1): ") and "LP1" in kept[1]
    assert "stopped: UZ4 reached" in kept[1] and "turns 1.10654 → 1" in kept[1]
    assert "extension = " in term.getvalue()  # the live (rewritten) line shows the monitor


def test_progress_plain_log_lines_and_quiet(bratu_cfg, tmp_path, caplog, capsys):
    cfg = config.load(bratu_cfg)
    with caplog.at_level(logging.INFO, logger="rodcont.progress"):
        runner.run(cfg, tmp_path / "p", RunProgress(None, "u_max", interval=0.0))
    lines = [r.getMessage() for r in caplog.records if r.name == "rodcont.progress"]
    assert lines and all(x.startswith("branch 1: ") for x in lines)
    assert "u_max = " in lines[-1] and "[EP1" in lines[-1]
    assert main(["-q", "run", str(bratu_cfg), "--out", str(tmp_path / "q")]) == 0
    assert capsys.readouterr().out == ""


def test_tension_continuation_at_fixed_turns_matches_reruns(tmp_path):
    """The recipe of docs/sweep.md: from a labelled point of one run (f = 10, n = 0.9 on the
    buckled branch, past its second fold) continue in tension at fixed n; the extension at
    three forces equals that of independent runs at those forces (each followed in n)."""
    first = runner.run(_rod_cfg(), tmp_path / "f10")
    uz = [p for p in first["special_points"] if p["type"] == "UZ" and p["branch"] == 2]
    assert [round(p["parameters"]["turns"], 9) for p in uz] == [0.9, 0.9, 1.0]
    start = uz[1]  # past LP2 (the plectoneme side)
    forces = (12.0, 14.0, 16.0)
    cont = runner.run(
        _rod_cfg(
            **{
                "continuation.parameter": "tension",
                "continuation.ds": 0.5,
                "continuation.ds_max": 1.0,
                "continuation.max_steps": 50,
                "continuation.restart": f"{tmp_path}/f10/solutions/{start['label']}.npz",
                "continuation.bounds": "{tension: [5.0, 16.5]}",
                "continuation.switch.at": "[]",
                "continuation.events": "["
                + ", ".join(f"{{monitor: tension, value: {f}}}" for f in forces)
                + "]",
            }
        ),
        tmp_path / "in_f",
    )
    at = {
        round(p["parameters"]["tension"], 9): p for p in cont["special_points"] if p["type"] == "UZ"
    }
    assert sorted(at) == list(forces)
    for f in forces:
        assert abs(at[f]["parameters"]["turns"] - 0.9) < 1e-12  # n stayed fixed
        rerun = runner.run(_rod_cfg(**{"load.tension": f}), tmp_path / f"f{f:g}")
        ref = [p for p in rerun["special_points"] if p["type"] == "UZ" and p["branch"] == 2]
        # same fold structure; measured difference <= 1.5e-13 (both ntst 10, adapted meshes)
        assert abs(at[f]["monitors"]["extension"] - ref[1]["monitors"]["extension"]) < 2e-12
    # the extension grows with the force at fixed n: not a constant copied along
    ext = [at[f]["monitors"]["extension"] for f in forces]
    assert ext[0] > start["monitors"]["extension"] + 0.02 and ext == sorted(ext)
