"""From a validated config to a finished run: problem → discretisation → branches → files."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .bvp import BVP
from .collocation import Collocation
from .config import ConfigError
from .continuation import Continuer, Event, Settings, not_observable
from .correctors import make_corrector
from .problems import resolve
from .results import ResultWriter, load_point, versions

log = logging.getLogger(__name__)


def build_problem(cfg: dict) -> BVP:
    try:
        factory = resolve(cfg["problem"])
    except (KeyError, FileNotFoundError, AttributeError) as e:
        raise ConfigError(str(e).strip("'\"")) from None
    kwargs = dict(cfg["problem_options"])
    scene = {k: {kk: vv for kk, vv in cfg[k].items() if vv is not None}
             for k in ("rod", "load", "units")}
    if getattr(factory, "accepts_scene", False):  # rod scenes take the rod/load/units sections
        kwargs.update(scene)
    elif any(scene["rod"].values()) or any(scene["load"].values()):
        raise ConfigError(f"rod/load sections given but problem {cfg['problem']!r} is not a "
                          "rod scene")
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


def run(cfg: dict, out: str | Path | None = None,
        progress: Callable[[str, Any, Any], None] | None = None) -> dict[str, Any]:
    """Run a validated config; results are written to ``out`` while the run goes.

    ``progress`` is the results writer's listener (:class:`rodcont.progress.RunProgress`)."""
    out = out or cfg["output"]["dir"] or f"out/{Path(cfg.get('_source', 'run')).stem}"
    prob = build_problem(cfg)
    restart = cfg["continuation"]["restart"]
    saved = _read_restart(restart) if restart else None
    if saved is not None:
        # a saved solution is one at its own parameter values: they are the run's, except
        # those the config's `parameters:` section sets (as AUTO's PAR at a restart)
        for k, v in saved["params"].items():
            if k in prob.parameters and k not in cfg["parameters"]:
                prob.parameters[k] = float(v)
    st = settings_from(cfg, prob)
    free = [st.parameter] + [f for f in prob.free if f != st.parameter]
    for f in cfg["continuation"]["free"]:
        if f not in free:
            free.append(f)
    d, s = cfg["discretization"], cfg["solver"]
    meta = {"problem": prob.name, "config": {k: v for k, v in cfg.items() if k != "_source"},
            "source": cfg.get("_source"), "versions": versions(),
            "parameters": list(prob.parameters), "monitors": [m.name for m in prob.monitors],
            "continuation_parameter": st.parameter, "problem_metadata": prob.metadata,
            "finished": False}  # true once every branch has ended normally (sweeps resume)
    writer = ResultWriter(out, meta, listener=progress)
    t0 = time.perf_counter()
    coll = Collocation(prob, d["ntst"], d["ncol"], free, compiled=s["compile"])
    corrector = make_corrector(s["corrector"], float(s["tolerance"]), s["max_iterations"])
    cont = Continuer(coll, corrector, st, prob.parameters, writer)
    if cfg["continuation"]["switch"]["at"]:
        coll.second_derivative()  # a model derivative the branch switching needs: build it now
    build_s = time.perf_counter() - t0
    writer.timing.update({"build_s": build_s, "compiled": coll.compiled})
    try:
        if saved is not None:
            start = _restart_point(cont, saved, restart)
        else:
            start = cont.start(initial_guess(coll, prob, cont.mesh),
                               direction=np.sign(st.ds))
        main = cont.follow(start, label_start=True)
        _switch(cfg, cont, st, [main])
        writer.meta["finished"] = True
    finally:
        writer.timing.update({"continuation_s": cont.stats.continuation_s,
                              "steps": cont.stats.steps,
                              "newton_iterations": cont.stats.newton_iterations,
                              "failed_steps": cont.stats.failed_steps})
        writer.write_summary()
    summary = {"out": str(out), "special_points": writer.special, "timing": writer.timing,
               "branches": writer.branches}
    if cfg["output"]["plot"]:
        from .plotting import plot_all
        plot_all(out, x=cfg["output"]["plot_x"], y=cfg["output"]["plot_y"])
    return summary


def _switch(cfg: dict, cont: Continuer, st: Settings, branches) -> None:
    sw = cfg["continuation"]["switch"]
    if not sw["at"]:
        return
    if sw["max_steps"] is not None:
        st.max_steps = sw["max_steps"]
    if sw["ds"] is not None:
        st.ds = float(sw["ds"])
    if sw["ds_max"] is not None:
        st.ds_max = float(sw["ds_max"])
    if sw["bounds"]:
        st.bounds = {k: (float(v[0]), float(v[1])) for k, v in sw["bounds"].items()}
    special = {p.label: p for b in branches for p in b.special}
    for label in sw["at"]:
        if label not in special:
            raise ConfigError(f"continuation.switch.at: no point labelled {label!r} "
                              f"(found {sorted(special)})")
        if special[label].type != "BP":
            raise ConfigError(f"continuation.switch.at: {label} is a {special[label].type}, "
                              "not a branch point")
        cont.switch(special[label], both=sw["both_directions"])


def _read_restart(path: str) -> dict:
    try:
        return load_point(path)
    except (OSError, KeyError, ValueError) as e:
        raise ConfigError(f"continuation.restart: cannot read {path}: {e}") from None


def _restart_point(cont: Continuer, d: dict, path: str):
    free = list(cont.coll.free)
    saved_free = [str(f) for f in d.get("free", free)]
    n = cont.coll.n_states_total
    if saved_free != free and len(d["u"]) - len(saved_free) == n:
        # another continuation parameter (e.g. tension at fixed turns): the unknowns are the
        # saved states and the new free parameters' saved values; the tangent is the new
        # problem's, from a correction at fixed continuation parameter
        missing = [f for f in free if f not in d["params"]]
        if missing:
            raise ConfigError(f"continuation.restart: {path} has no value of {missing}")
        u = np.concatenate([d["u"][:n], [d["params"][f] for f in free]])
        cont.use_mesh(d["mesh"])
        return cont.start(u, direction=np.sign(cont.set.ds))
    if len(d["u"]) != cont.coll.size:
        raise ConfigError(f"continuation.restart: {path} has {len(d['u'])} unknowns, this "
                          f"discretisation {cont.coll.size} (same ntst/ncol/free needed)")
    t = np.array(d["tangent"]) * (1 if cont.set.ds > 0 else -1)
    return cont.point(np.array(d["u"]), d["mesh"], t)
