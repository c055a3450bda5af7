"""Sweeps: every combination of grid values is one ordinary run, in its own folder.

``rodcont sweep CONFIG --grid KEY=V1,V2 ... --out DIR`` plans the runs (each one's config is
loaded, overridden and validated exactly as ``rodcont run --set KEY=V`` would, and its problem
built, before anything runs), runs them in local worker processes or on a Dask distributed
cluster, and writes::

    DIR/<name>/          one ordinary run folder per combination (+ run.log, its log)
    DIR/sweep.json       {"runs": [{"settings", "dir", "status", "error", "timing",
                          "special_points"}, ...]}, rewritten as runs finish
    DIR/sweep.csv        one row per special point, the grid values as columns
    DIR/sweep_<y>_vs_<x>.png   the runs' diagrams overlaid, coloured by the grid value

A run whose folder holds a finished ``summary.json`` (``"finished": true``) is not run again.
"""

from __future__ import annotations

import csv
import itertools
import json
import logging
import os
import re
import signal
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import config
from .config import ConfigError

log = logging.getLogger(__name__)

STATUSES = ("ok", "failed", "interrupted", "pending")


@dataclass
class Job:
    """One run of a sweep: its grid settings, validated config and folder."""

    settings: dict[str, Any]
    name: str
    cfg: dict
    out: Path
    result: dict[str, Any] = field(default_factory=dict)


# -- planning -------------------------------------------------------------------------------
def split_values(raw: str) -> list[str]:
    """``V1,V2,...`` split at the commas outside brackets, braces and quotes (``[0,1],[0,2]``
    is two lists); each item is then typed as YAML, as a ``--set`` value is."""
    items, depth, quote, cur = [], 0, "", []
    for ch in raw:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            items.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    items.append("".join(cur).strip())
    return items


def parse_grid(texts: list[str]) -> dict[str, list[str]]:
    """``["KEY=V1,V2", ...]`` → ``{KEY: ["V1", "V2"]}`` (values still as text); a missing
    ``=``, an empty list or item, a repeated key or value raises :class:`ConfigError` naming
    the key."""
    grid: dict[str, list[str]] = {}
    for text in texts:
        if "=" not in text:
            raise ConfigError(f"--grid expects KEY=V1,V2,..., got {text!r}")
        key, raw = (s.strip() for s in text.split("=", 1))
        if key in grid:
            raise ConfigError(f"--grid {key}: given twice")
        items = split_values(raw)
        if not raw.strip() or any(not i for i in items):
            raise ConfigError(f"--grid {key}: empty value list or item in {raw!r}")
        typed = [config.parse_override(f"{key}={i}")[1] for i in items]
        for a, b in itertools.combinations(range(len(typed)), 2):
            if typed[a] == typed[b] and type(typed[a]) is type(typed[b]):
                raise ConfigError(f"--grid {key}: value {items[a]!r} given twice")
        grid[key] = items
    if not grid:
        raise ConfigError("sweep: give at least one --grid KEY=V1,V2,...")
    return grid


def _check(path: str | Path, overrides: list[str], where: str) -> dict:
    """The config of these overrides, validated and its problem built (as ``rodcont run``
    would, up to the first step); errors are prefixed with ``where``."""
    from .runner import build_problem, settings_from

    try:
        cfg = config.load(path, overrides)
        settings_from(cfg, build_problem(cfg))
        restart = cfg["continuation"]["restart"]
        if restart and not Path(restart).is_file():
            raise ConfigError(f"continuation.restart: file not found: {restart}")
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None
    return cfg


def run_name(settings: dict[str, str]) -> str:
    """A folder name from a run's grid settings (``tension=10,radius=0.02``): each key's last
    part where that is unambiguous, its values as typed, unsafe characters replaced."""
    short = [k.split(".")[-1] for k in settings]
    keys = short if len(set(short)) == len(short) else list(settings)
    parts = [f"{k}={v}" for k, v in zip(keys, settings.values(), strict=True)]
    return re.sub(r"[^A-Za-z0-9._+=,-]", "_", ",".join(parts))


def plan(
    path: str | Path,
    grid_texts: list[str],
    overrides: list[str] | None = None,
    out: str | Path = "out/sweep",
) -> list[Job]:
    """Every combination of the grids as a :class:`Job`, all validated before any runs.

    Raises
    ------
    ConfigError
        One line naming the grid key (or the combination) whose value cannot be run.
    """
    overrides = list(overrides or [])
    grid = parse_grid(grid_texts)
    _check(path, overrides, "config")
    set_keys = {o.split("=", 1)[0].strip() for o in overrides}
    for key, items in grid.items():
        if key in set_keys:
            raise ConfigError(f"--grid {key}: also given with --set")
        for item in items:  # each value alone first, so that an error names its key
            _check(path, overrides + [f"{key}={item}"], f"--grid {key}={item}")
    out = Path(out).resolve()  # absolute: Dask workers may run elsewhere
    jobs, names = [], set()
    for combo in itertools.product(*grid.values()):
        raw = dict(zip(grid, combo, strict=True))
        sets = [f"{k}={v}" for k, v in raw.items()]
        cfg = _check(path, overrides + sets, "--grid " + ", ".join(sets))
        _absolute_paths(cfg)
        name = run_name(raw)
        if name in names:
            raise ConfigError(f"--grid: two combinations share the folder name {name!r}")
        names.add(name)
        settings = {k: config.parse_override(f"{k}={v}")[1] for k, v in raw.items()}
        jobs.append(Job(settings, name, cfg, out / name))
    return jobs


def _absolute_paths(cfg: dict) -> None:
    """Paths in a config are relative to where the sweep was started; workers may not be."""
    c = cfg["continuation"]
    if c["restart"]:
        c["restart"] = str(Path(c["restart"]).resolve())
    if ":" in cfg["problem"] and cfg["problem"].split(":", 1)[0].endswith(".py"):
        file, name = cfg["problem"].rsplit(":", 1)
        cfg["problem"] = f"{Path(file).resolve()}:{name}"


# -- one run (in a worker) ------------------------------------------------------------------
class SweepStopped(KeyboardInterrupt):
    """Raised in a run when its sweep stops it (SIGTERM from the sweep's Ctrl-C)."""


def _on_sigterm(signum, frame):  # the sweep stopping: end the run as Ctrl-C would
    raise SweepStopped("sweep stopped")


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0] if text else ''}".rstrip(": ")


def run_job(cfg: dict, out: str) -> dict[str, Any]:
    """Run one config into ``out`` (in a worker process or a Dask worker); its log goes to
    ``out/run.log``. Never raises for a failing run: returns ``{"status", "error", "timing",
    "special_points"}`` (special points as far as the run got)."""
    from .linalg import single_threaded_blas
    from .runner import run

    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(out_dir / "run.log", mode="w")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    pkg = logging.getLogger("rodcont")
    old_level = pkg.level
    pkg.addHandler(handler)
    pkg.setLevel(logging.INFO)
    main = threading.current_thread() is threading.main_thread()
    old_term = signal.signal(signal.SIGTERM, _on_sigterm) if main else None
    t0, started = time.perf_counter(), time.time()
    status, error, stopped = "ok", None, False
    try:
        with single_threaded_blas():  # one worker, one core
            run(cfg, out_dir)
    except Exception as e:
        status, error = "failed", _first_line(e)
        pkg.exception("run failed")
    except SweepStopped:
        status, error, stopped = "interrupted", "sweep stopped", True
    except KeyboardInterrupt:
        status, error = "interrupted", "stopped before the end"
    finally:
        if main:
            signal.signal(signal.SIGTERM, old_term)
        pkg.removeHandler(handler)
        pkg.setLevel(old_level)
        handler.close()
    if stopped:  # the run's files are closed; the worker must not take a queued run next
        os._exit(1)
    summary = _read_summary(out_dir) or {}
    timing = {
        **summary.get("timing", {}),
        "wall_s": time.perf_counter() - t0,
        "started": started,
        "host": socket.gethostname(),
        "pid": os.getpid(),
    }
    return {
        "status": status,
        "error": error,
        "timing": timing,
        "special_points": summary.get("special_points", []),
    }


def _read_summary(out: Path) -> dict | None:
    try:
        return json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return None


def finished(out: Path) -> dict | None:
    """The summary of a run folder whose run ended normally (None otherwise)."""
    s = _read_summary(out)
    return s if s and s.get("finished") else None


def _init_worker() -> None:
    # Ctrl-C is the sweep's to handle: it stops the workers itself
    signal.signal(signal.SIGINT, signal.SIG_IGN)


# -- backends -------------------------------------------------------------------------------
class LocalBackend:
    """Worker processes on this machine (spawned: no state shared with the parent)."""

    def __init__(self, workers: int):
        self.slots = workers
        self.pool = self._pool()

    def _pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(
            self.slots, mp_context=multiprocessing.get_context("spawn"), initializer=_init_worker
        )

    def submit(self, job: Job):
        return self.pool.submit(run_job, job.cfg, str(job.out))

    @staticmethod
    def outcome(fut) -> dict[str, Any] | None:
        """The job's result if its future is done; None while it runs or when its pool broke
        (:meth:`recover`)."""
        from concurrent.futures.process import BrokenProcessPool

        if not fut.done():
            return None
        if fut.cancelled():
            return {"status": "failed", "error": "cancelled"}
        try:
            return fut.result()
        except BrokenProcessPool:
            return None
        except Exception as e:
            return {"status": "failed", "error": _first_line(e)}

    def recover(self, futures: dict, started: float) -> dict:
        """After a worker process died (a crash in compiled code, the OOM killer), which
        breaks the whole pool: the runs that had started are failures, the others go to a
        new pool. Returns the new futures."""
        if not getattr(self.pool, "_broken", False):
            return futures
        self.pool.shutdown(wait=True)
        self.pool = self._pool()
        new = {}
        for job in futures.values():
            log_file = job.out / "run.log"
            if log_file.is_file() and log_file.stat().st_mtime >= started:
                job.result = {
                    "status": "failed",
                    "timing": {},
                    "special_points": [],
                    "error": "the worker process died during the run (a crash, or "
                    "killed); its files hold what it computed",
                }
                _report(job)
            else:
                new[self.submit(job)] = job
        return new

    def stop(self, now: bool) -> None:
        if not now:
            self.pool.shutdown(wait=True)
            return
        procs = list((getattr(self.pool, "_processes", None) or {}).values())
        self.pool.shutdown(wait=False, cancel_futures=True)
        # SIGTERM: a running job ends as after Ctrl-C (files closed) and its worker exits;
        # an idle worker exits at once
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(10)
            if p.is_alive():
                p.kill()


class DaskBackend:
    """An existing Dask distributed cluster (``pip install "rodcont[dask]"``)."""

    def __init__(self, address: str):
        try:
            from distributed import Client
        except ImportError:
            raise ConfigError('--scheduler needs Dask: pip install "rodcont[dask]"') from None
        try:
            self.client = Client(address, timeout=10, set_as_default=False)
        except OSError as e:
            raise ConfigError(f"--scheduler {address}: cannot connect ({e})") from None
        self.slots = max(1, sum(self.client.nthreads().values()))

    def submit(self, job: Job):
        return self.client.submit(
            run_job, job.cfg, str(job.out), pure=False, key=job.name + "-" + os.urandom(4).hex()
        )

    @staticmethod
    def outcome(fut) -> dict[str, Any] | None:
        if fut.status == "finished":
            return fut.result()
        if fut.status in ("error", "lost", "cancelled"):
            try:
                fut.result()
            except Exception as e:  # includes CancelledError (e.g. its worker was lost)
                return {"status": "failed", "error": _first_line(e)}
            return {"status": "failed", "error": f"task {fut.status}"}
        return None

    def stop(self, now: bool) -> None:
        # pending tasks are cancelled; tasks already running on the cluster finish there
        self.client.close()


# -- the sweep ------------------------------------------------------------------------------
def run_sweep(
    jobs: list[Job],
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    progress=None,
    meta: dict | None = None,
) -> list[Job]:
    """Run the jobs (skipping finished ones), record them in ``out/sweep.json`` as they end,
    then write ``sweep.csv`` and the overlay figure.

    Parameters
    ----------
    jobs
        From :func:`plan`.
    workers
        Local worker processes (default: the core count); ignored with ``scheduler``.
    scheduler
        ``tcp://HOST:PORT`` of a Dask distributed scheduler.
    progress
        Called as ``progress(counts, elapsed_s)`` (see :class:`rodcont.progress.SweepProgress`)
        and ``progress.finish(...)``; None for silence.

    A ``KeyboardInterrupt`` stops the workers (running runs end as after Ctrl-C, their files
    closed), writes what has finished and is raised again.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = dict(meta or {})
    todo = []
    for job in jobs:
        done = finished(job.out)
        if done is not None:
            job.result = {
                "status": "ok",
                "error": None,
                "resumed": True,
                "timing": done.get("timing", {}),
                "special_points": done.get("special_points", []),
            }
        else:
            job.result = {"status": "pending", "error": None, "timing": {}, "special_points": []}
            todo.append(job)
    log.info(
        "sweep: %d runs, %d finished before, %d to run", len(jobs), len(jobs) - len(todo), len(todo)
    )
    t0, started = time.perf_counter(), time.time()
    meta.update(backend=f"dask {scheduler}" if scheduler else "local", runs=len(jobs))
    write_json(out, jobs, meta)
    backend = None
    try:
        if todo:
            backend = (
                DaskBackend(scheduler)
                if scheduler
                else LocalBackend(workers or os.cpu_count() or 1)
            )
            meta["slots"] = backend.slots
            futures = {backend.submit(j): j for j in todo}
            while futures:
                for fut in list(futures):
                    res = backend.outcome(fut)
                    if res is not None:
                        job = futures.pop(fut)
                        job.result = res
                        _report(job)
                        write_json(out, jobs, meta)
                if isinstance(backend, LocalBackend):
                    futures = backend.recover(futures, started)
                if progress:
                    progress(_counts(jobs, len(futures), backend.slots), time.perf_counter() - t0)
                if futures:
                    time.sleep(0.1)
            backend.stop(now=False)
            backend = None
    except BaseException:
        if backend is not None:
            backend.stop(now=True)
        for job in todo:  # started by this sweep, result not collected
            f = job.out / "summary.json"
            if job.result["status"] != "pending" or not f.is_file() or f.stat().st_mtime < started:
                continue
            done = finished(job.out)
            if done is not None:  # it ended just before the stop
                job.result.update(
                    status="ok",
                    timing=done.get("timing", {}),
                    special_points=done.get("special_points", []),
                )
            else:
                job.result.update(status="interrupted", error="sweep stopped")
        raise
    finally:
        meta["elapsed_s"] = time.perf_counter() - t0
        write_json(out, jobs, meta)
        write_csv(out, jobs)
        try:
            plot_sweep(out, jobs)
        except Exception as e:  # a figure must not hide the results
            log.warning("sweep figure not drawn: %s", e)
        if progress:
            progress.finish(_counts(jobs, 0, 0), time.perf_counter() - t0)
    return jobs


def _counts(jobs: list[Job], unfinished: int, slots: int) -> dict[str, int]:
    c = {s: sum(j.result["status"] == s for j in jobs) for s in STATUSES}
    c["total"] = len(jobs)
    c["running"] = min(unfinished, slots)
    return c


def _report(job: Job) -> None:
    r = job.result
    if r["status"] == "ok":
        log.info(
            "%s: ok in %.1f s (%s)",
            job.name,
            r["timing"].get("wall_s", float("nan")),
            " ".join(p["label"] for p in r["special_points"]),
        )
    else:
        log.warning("%s: %s: %s (log: %s)", job.name, r["status"], r["error"], job.out / "run.log")


# -- outputs --------------------------------------------------------------------------------
def write_json(out: Path, jobs: list[Job], meta: dict) -> None:
    doc = {**meta, "runs": [{"settings": j.settings, "dir": str(j.out), **j.result} for j in jobs]}
    tmp = out / "sweep.json.tmp"
    tmp.write_text(json.dumps(doc, indent=2, default=str))
    tmp.replace(out / "sweep.json")


def write_csv(out: Path, jobs: list[Job]) -> Path:
    """One row per special point of every run, the grid values first."""
    keys = list(jobs[0].settings) if jobs else []
    params: dict[str, None] = {}
    monitors: dict[str, None] = {}
    rows = []
    for j in jobs:
        for sp in j.result.get("special_points", []):
            params.update(dict.fromkeys(sp["parameters"]))
            monitors.update(dict.fromkeys(sp["monitors"]))
            rows.append(
                {
                    **{k: _cell(v) for k, v in j.settings.items()},
                    "run": j.name,
                    "status": j.result["status"],
                    "label": sp["label"],
                    "type": sp["type"],
                    "branch": sp["branch"],
                    "step": sp["step"],
                    **{k: repr(float(v)) for k, v in sp["parameters"].items()},
                    **{k: _num(v) for k, v in sp["monitors"].items()},
                }
            )
    cols = (
        keys
        + ["run", "status", "label", "type", "branch", "step"]
        + [p for p in params if p not in keys]
        + [m for m in monitors if m not in params]
    )
    path = out / "sweep.csv"
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return path


def _cell(v: Any) -> Any:
    return json.dumps(v) if isinstance(v, list | dict | bool) or v is None else v


def _num(v: Any) -> Any:
    return repr(float(v)) if isinstance(v, int | float) else v


def plot_sweep(
    out: Path, jobs: list[Job], x: str | None = None, y: str | None = None
) -> Path | None:
    """Every run's branches, ``y`` against ``x`` (default: the config's ``plot_x``/``plot_y``,
    else the continuation parameter and first monitor), coloured by the grid value (a colour
    bar) for one numeric grid key, else by run in grid order."""
    from .plotting import MARKERS, plt, read_branch

    runs = [(j, s) for j in jobs if j.result["status"] != "pending" and (s := _read_summary(j.out))]
    if not runs:
        return None
    first = runs[0][1]
    o = jobs[0].cfg["output"]
    x = x or o["plot_x"] or first["continuation_parameter"]
    y = y or o["plot_y"] or (first["monitors"] or first["parameters"])[0]
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    cmap = plt.get_cmap("viridis")
    keys = list(jobs[0].settings)
    values = [j.settings[keys[0]] for j, _ in runs]
    by_value = (
        len(keys) == 1
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        and len(set(values)) > 1
    )
    if by_value:  # one numeric grid key: colour by its value (log scale over decades)
        import matplotlib.colors as mcolors

        lo, hi = min(values), max(values)
        norm = mcolors.LogNorm(lo, hi) if lo > 0 and hi / lo >= 20 else mcolors.Normalize(lo, hi)
        fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label=keys[0])
    for i, (job, summary) in enumerate(runs):
        colour = cmap(norm(values[i]) if by_value else i / max(1, len(runs) - 1))
        label = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in job.settings.items())
        for br in summary["branches"]:
            f = job.out / br["file"]
            data = read_branch(f) if f.is_file() else {}
            if x in data and y in data:
                ax.plot(data[x], data[y], "-", color=colour, lw=1.3, label=label)
                label = None
        for sp in summary["special_points"]:
            vals = {**sp["parameters"], **sp["monitors"]}
            if sp["type"] in ("BP", "LP") and x in vals and y in vals:
                ax.plot(vals[x], vals[y], MARKERS[sp["type"]][0], color=colour, mfc="none")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(f"sweep over {', '.join(jobs[0].settings)} ({len(runs)} runs; ○ LP, □ BP)")
    ax.grid(alpha=0.3)
    if len(runs) <= 16:
        ax.legend(fontsize=8)
    path = out / f"sweep_{y}_vs_{x}.png"
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
