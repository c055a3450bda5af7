"""From a validated config to a finished run: problem → discretisation → branches → files."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from .bvp import BVP
from .collocation import Collocation
from .config import ConfigError
from .continuation import Continuer, Event, Settings, SwitchSettings, not_observable
from .correctors import make_corrector
from .problems import resolve
from .results import ResultWriter, load_point, versions
from .run import Run

log = logging.getLogger(__name__)


def build_problem(cfg: dict) -> BVP:
    try:
        factory = resolve(cfg["problem"])
    except (KeyError, FileNotFoundError, AttributeError) as e:
        raise ConfigError(str(e).strip("'\"")) from None
    kwargs = dict(cfg["problem_options"])
    scene = {k: {kk: vv for kk, vv in cfg[k].items() if vv is not None}
             for k in ("rod", "load", "units", "contact")}
    if not scene["contact"]:  # only the scenes with self-contact take the section
        del scene["contact"]
    if getattr(factory, "accepts_scene", False):  # rod scenes take the rod/load/units sections
        kwargs.update(scene)
    elif any(scene["rod"].values()) or any(scene["load"].values()) or "contact" in scene:
        raise ConfigError(f"rod/load/contact sections given but problem {cfg['problem']!r} is "
                          "not a rod scene")
    try:
        prob = factory(**kwargs)
    except TypeError as e:
        raise ConfigError(f"problem_options: {e}") from None
    except ValueError as e:  # impossible physical values reported by the scene
        raise ConfigError(str(e)) from None
    for k, v in cfg["parameters"].items():
        if k not in prob.parameters:
            raise ConfigError(f"parameters.{k}: not a parameter of problem {prob.name!r} "
                              f"(has {list(prob.parameters)})")
        prob.parameters[k] = float(v)
    return prob


def settings_from(cfg: dict, prob: BVP) -> Settings:
    c, d = cfg["continuation"], cfg["discretization"]
    par = c["parameter"]
    if par not in prob.parameters:
        raise ConfigError(f"continuation.parameter: {par!r} is not a parameter of "
                          f"{prob.name!r} (has {list(prob.parameters)})")
    bounds = {k: (float(v[0]), float(v[1])) for k, v in c["bounds"].items()}
    keys = [(f"continuation.bounds.{k}", k) for k in bounds] + [
        (f"continuation.events[{i}].monitor", e["monitor"]) for i, e in enumerate(c["events"])]
    for key, name in keys:
        why = not_observable(name, prob.parameters, prob.monitors)
        if why:
            raise ConfigError(f"{key}: {why} (problem {prob.name!r})")
    direction = c["direction"]
    if c["start"] is not None:
        prob.parameters[par] = float(c["start"])
    if c["stop"] is not None:
        start = prob.parameters[par]
        if c["stop"] == start:
            raise ConfigError("continuation.stop equals the start value")
        lo, hi = sorted((start, float(c["stop"])))
        span = hi - lo
        # the start side is left open by a margin so that the run does not stop at once
        bounds[par] = (lo - span, hi) if c["stop"] > start else (lo, hi + span)
        direction = 1 if c["stop"] > start else -1
    adapt = d["adapt"]
    adapt_every = (3 if adapt else 0) if isinstance(adapt, bool) else int(adapt)
    return Settings(
        parameter=par, ds=float(c["ds"]) * direction, ds_min=float(c["ds_min"]),
        ds_max=float(c["ds_max"]), max_steps=c["max_steps"], bounds=bounds,
        events=[Event(e["monitor"], float(e["value"]), bool(e.get("stop", False)))
                for e in c["events"]],
        detect_folds=c["detect_folds"], detect_branch_points=c["detect_branch_points"],
        theta=float(c["theta"]), adapt_every=adapt_every,
        error_tolerance=float(d["error_tolerance"]), locate_tolerance=float(c["locate_tolerance"]),
        bp_test=c["bp_test"], nullspace_dimension=c["nullspace_dimension"],
        chord=cfg["solver"]["chord"],
    )


def initial_guess(coll: Collocation, prob: BVP, mesh: np.ndarray) -> np.ndarray:
    fns = []
    for seg in prob.segments:
        if seg.guess is None:
            raise ConfigError(f"problem {prob.name!r}: segment {seg.name!r} has no starting "
                              "guess; give one or start from a saved solution (restart)")
        fns.append(lambda s, g=seg.guess: g(s, prob.parameters))
    return coll.from_function(mesh, fns, [prob.parameters[f] for f in coll.free])


def run(cfg: dict, out: str | Path | None = None) -> dict[str, Any]:
    """Run a validated config; results are written to ``out`` while the run goes."""
    out = out or cfg["output"]["dir"] or f"out/{Path(cfg.get('_source', 'run')).stem}"
    prob = build_problem(cfg)
    st = settings_from(cfg, prob)
    free = [st.parameter] + [f for f in prob.free if f != st.parameter]
    for f in cfg["continuation"]["free"]:
        if f not in free:
            free.append(f)
    d, s = cfg["discretization"], cfg["solver"]
    meta = {"problem": prob.name, "config": {k: v for k, v in cfg.items() if k != "_source"},
            "source": cfg.get("_source"), "versions": versions(),
            "parameters": list(prob.parameters), "monitors": [m.name for m in prob.monitors],
            "continuation_parameter": st.parameter, "problem_metadata": prob.metadata}
    writer = ResultWriter(out, meta)
    extra_free = [f for f in free if f != st.parameter and f not in prob.free]

    def make_continuer(problem, settings, writer, stats):  # every problem of the run
        names = [settings.parameter] + [f for f in problem.free if f != settings.parameter]
        names += [f for f in extra_free if f not in names and f in problem.parameters]
        coll = Collocation(problem, d["ntst"], d["ncol"], names, compiled=s["compile"])
        corrector = make_corrector(s["corrector"], float(s["tolerance"]), s["max_iterations"])
        return Continuer(coll, corrector, settings, problem.parameters, writer, stats=stats)

    t0 = time.perf_counter()
    run_ = getattr(prob, "run_class", Run)(make_continuer, writer)  # e.g. contact scenes
    cont = run_.continuer(prob, st)
    coll = cont.coll
    if cfg["continuation"]["switch"]["at"]:
        coll.second_derivative()  # a model derivative the branch switching needs: build it now
    build_s = time.perf_counter() - t0
    writer.timing.update({"build_s": build_s, "compiled": coll.compiled})
    try:
        restart = cfg["continuation"]["restart"]
        if restart:
            start = _restart_point(cont, restart)
        else:
            start = cont.start(initial_guess(coll, prob, cont.mesh),
                               direction=np.sign(st.ds))
        branches = run_.follow(cont, start, label_start=True)
        _switch(cfg, run_, branches)
    finally:
        stats = run_.stats
        writer.timing.update({"continuation_s": stats.continuation_s, "steps": stats.steps,
                              "newton_iterations": stats.newton_iterations,
                              "failed_steps": stats.failed_steps})
        writer.write_summary()
    summary = {"out": str(out), "special_points": writer.special, "timing": writer.timing,
               "branches": writer.branches}
    if cfg["output"]["plot"]:
        from .plotting import plot_all
        plot_all(out, x=cfg["output"]["plot_x"], y=cfg["output"]["plot_y"])
    return summary


def _switch(cfg: dict, run_: Run, branches) -> None:
    sw = cfg["continuation"]["switch"]
    if not sw["at"]:
        return
    switch = SwitchSettings(
        ds=None if sw["ds"] is None else float(sw["ds"]),
        ds_max=None if sw["ds_max"] is None else float(sw["ds_max"]),
        max_steps=sw["max_steps"],
        bounds={k: (float(v[0]), float(v[1])) for k, v in sw["bounds"].items()} or None,
        side="both" if sw["both_directions"] else "positive")
    special = {p.label: (p, b) for b in branches for p in b.special}
    owner = {id(b): c for b, c in run_.continuers}  # the Continuer of each branch
    for label in sw["at"]:
        if label not in special:
            raise ConfigError(f"continuation.switch.at: no point labelled {label!r} "
                              f"(found {sorted(special)})")
        bp, br = special[label]
        if bp.type != "BP":
            raise ConfigError(f"continuation.switch.at: {label} is a {bp.type}, "
                              "not a branch point")
        run_.switch(owner[id(br)], bp, settings=switch)


def _restart_point(cont: Continuer, path: str):
    try:
        d = load_point(path)
    except (OSError, KeyError, ValueError) as e:
        raise ConfigError(f"continuation.restart: cannot read {path}: {e}") from None
    if len(d["u"]) != cont.coll.size:
        raise ConfigError(f"continuation.restart: {path} has {len(d['u'])} unknowns, this "
                          f"discretisation {cont.coll.size} (same ntst/ncol/free needed)")
    t = np.array(d["tangent"]) * (1 if cont.set.ds > 0 else -1)
    return cont.point(np.array(d["u"]), d["mesh"], t)
