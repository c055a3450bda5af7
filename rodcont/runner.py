"""From a validated config to a finished run: problem → discretisation → branches → files."""

from __future__ import annotations

import inspect
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import registry
from .bvp import BVP
from .collocation import Collocation
from .config import ConfigError
from .continuation import Continuer, Event, Settings, SwitchSettings, not_observable
from .correctors import make_corrector
from .problems import UserCodeError, guard, is_builtin, resolve
from .results import ResultWriter, load_point, versions
from .run import Run

log = logging.getLogger(__name__)


class RunError(RuntimeError):
    """A run that failed after it had written results (kept in ``out``); the original
    exception is the ``__cause__``."""

    def __init__(self, message: str, out: str):
        self.out = out
        super().__init__(message)


def _base_dir(cfg: dict) -> Path | None:
    """The config file's folder: relative problem files are looked up there first."""
    src = cfg.get("_source")
    return Path(src).resolve().parent if src else None


def _beside_config(cfg: dict, path: str) -> str:
    """A relative path from the config: beside the config file if it exists there, else as
    given (the working directory), as problem files are found."""
    base = _base_dir(cfg)
    p = Path(path).expanduser()
    if not p.is_absolute() and base is not None and (base / p).exists():
        return str(base / p)
    return str(p)


def build_problem(cfg: dict) -> BVP:
    """The problem a validated config names, with its parameters set and its code guarded
    (:func:`rodcont.problems.guard`)."""
    return _make_problem(cfg)[0]


def _given(values: dict | None, schema: dict) -> bool:
    """Whether a config section holds anything besides its defaults."""
    return any(
        v is not None and v != schema[k][1]
        for k, v in (values or {}).items()
        if k in schema and not isinstance(schema[k], dict)
    )


def _make_problem(cfg: dict) -> tuple[BVP, bool]:
    """The problem, and whether its factory is a rod scene (reads the rod/load/units)."""
    spec = cfg["problem"]
    try:
        factory = resolve(spec, _base_dir(cfg))
    except (KeyError, FileNotFoundError, AttributeError) as e:
        raise ConfigError(e.args[0] if e.args else str(e)) from None
    kwargs = dict(cfg["problem_options"])
    kind = registry.kind_of(spec)
    if kind is not None:  # a scene takes its kind's sections (rod=..., load=..., ...)
        try:
            takes = set(inspect.signature(factory).parameters)
        except ValueError:
            takes = set(kind.sections)
        for k in kind.sections:  # an empty section only to a factory that names it
            given = {kk: vv for kk, vv in (cfg.get(k) or {}).items() if vv is not None}
            if given or k in takes:
                kwargs[k] = given
    for other in registry.kinds().values():
        if other is kind:
            continue
        given = [k for k in other.sections if _given(cfg.get(k), other.sections[k])]
        if given:
            raise ConfigError(
                f"section(s) {given} given but problem {spec!r} is not a "
                f"{other.name} scene ({other.name} scenes: "
                f"{sorted(other.factories)})"
            )
    is_scene = kind is not None
    try:  # the options must fit the factory's signature; what it raises itself is its own
        inspect.signature(factory).bind(**kwargs)
    except TypeError as e:
        raise ConfigError(f"problem_options: {e} (problem {spec!r})") from None
    except ValueError:  # no signature to check (a builtin or C callable): just call it
        pass
    try:
        prob = factory(**kwargs)
    except ValueError as e:
        if is_builtin(spec):  # impossible physical values reported by the scene
            raise ConfigError(str(e)) from None
        raise UserCodeError(f"problem factory {spec!r}", e) from e
    except Exception as e:
        raise UserCodeError(f"problem factory {spec!r}", e) from e
    if not isinstance(prob, BVP):
        raise ConfigError(
            f"problem: the factory {spec!r} returned {type(prob).__name__} "
            f"{prob!r:.60}, not a rodcont.bvp.BVP"
        )
    guard(prob)
    for k, v in cfg["parameters"].items():
        if k not in prob.parameters:
            raise ConfigError(
                f"parameters.{k}: not a parameter of problem {prob.name!r} "
                f"(has {list(prob.parameters)})"
            )
        prob.parameters[k] = float(v)
    return prob, is_scene


def settings_from(cfg: dict, prob: BVP) -> Settings:
    c, d = cfg["continuation"], cfg["discretization"]
    par = c["parameter"]
    if par not in prob.parameters:
        raise ConfigError(
            f"continuation.parameter: {par!r} is not a parameter of "
            f"{prob.name!r} (has {list(prob.parameters)})"
        )
    bounds = {k: (float(v[0]), float(v[1])) for k, v in c["bounds"].items()}
    keys = (
        [(f"continuation.bounds.{k}", k) for k in bounds]
        + [(f"continuation.switch.bounds.{k}", k) for k in c["switch"]["bounds"]]
        + [(f"continuation.events[{i}].monitor", e["monitor"]) for i, e in enumerate(c["events"])]
    )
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
        parameter=par,
        ds=float(c["ds"]) * direction,
        ds_min=float(c["ds_min"]),
        ds_max=float(c["ds_max"]),
        max_steps=c["max_steps"],
        bounds=bounds,
        events=[
            Event(e["monitor"], float(e["value"]), bool(e.get("stop", False))) for e in c["events"]
        ],
        detect_folds=c["detect_folds"],
        detect_branch_points=c["detect_branch_points"],
        theta=float(c["theta"]),
        adapt_every=adapt_every,
        error_tolerance=float(d["error_tolerance"]),
        locate_tolerance=float(c["locate_tolerance"]),
        bp_test=c["bp_test"],
        nullspace_dimension=c["nullspace_dimension"],
        chord=cfg["solver"]["chord"],
    )


def initial_guess(coll: Collocation, prob: BVP, mesh: np.ndarray) -> np.ndarray:
    fns = []
    for seg in prob.segments:
        if seg.guess is None:
            raise ConfigError(
                f"problem {prob.name!r}: segment {seg.name!r} has no starting "
                "guess; give one or start from a saved solution (restart)"
            )
        fns.append(lambda s, g=seg.guess: g(s, prob.parameters))
    return coll.from_function(mesh, fns, [prob.parameters[f] for f in coll.free])


def run(
    cfg: dict,
    out: str | Path | None = None,
    progress: Callable[[str, Any, Any], None] | None = None,
) -> dict[str, Any]:
    """Run a validated config; results are written to ``out`` while the run goes.

    ``progress`` is the results writer's listener (:class:`rodcont.progress.RunProgress`)."""
    out = out or cfg["output"]["dir"] or f"out/{Path(cfg.get('_source', 'run')).stem}"
    prob, scene = _make_problem(cfg)
    restart = cfg["continuation"]["restart"]
    if restart:
        restart = _beside_config(cfg, restart)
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
    kind = registry.kind_of(cfg["problem"])
    foreign = set(registry.sections()) - set(kind.sections if kind else ())
    stored = {
        k: v
        for k, v in cfg.items()  # a kind's sections only for its own scenes
        if k != "_source" and k not in foreign
    }
    meta = {
        "problem": prob.name,
        "config": stored,
        "scene_kind": kind.name if kind else None,
        "source": cfg.get("_source"),
        "versions": versions(),
        "parameters": list(prob.parameters),
        "monitors": [m.name for m in prob.monitors],
        "continuation_parameter": st.parameter,
        "problem_metadata": prob.metadata,
        "finished": False,
    }  # true once every branch has ended normally (sweeps resume)
    writer = ResultWriter(out, meta, listener=progress)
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
    columns = cont._columns()
    for k in ("plot_x", "plot_y"):  # checked now, not after the run
        if cfg["output"][k] not in (None, *columns):
            raise ConfigError(
                f"output.{k}: {cfg['output'][k]!r} is not a column of the branch "
                f"files (columns: {columns})"
            )
    if cfg["continuation"]["switch"]["at"]:
        coll.second_derivative()  # a model derivative the branch switching needs: build it now
    build_s = time.perf_counter() - t0
    writer.timing.update({"build_s": build_s, "compiled": coll.compiled})
    try:
        if saved is not None:
            start = _restart_point(cont, saved, restart)
        else:
            start = cont.start(initial_guess(coll, prob, cont.mesh), direction=np.sign(st.ds))
        probe_monitors(cont, start)
        try:
            branches = run_.follow(cont, start, label_start=True)
            _switch(cfg, run_, branches)
            _two_parameter(cfg, run_)
        except (ConfigError, UserCodeError):
            raise
        except Exception as e:
            if not writer.branches:
                raise
            raise RunError(f"{type(e).__name__}: {e}", str(out)) from e
        writer.meta["finished"] = True
    finally:
        stats = run_.stats
        writer.timing.update(
            {
                "continuation_s": stats.continuation_s,
                "steps": stats.steps,
                "newton_iterations": stats.newton_iterations,
                "failed_steps": stats.failed_steps,
            }
        )
        writer.write_summary()
    summary = {
        "out": str(out),
        "special_points": writer.special,
        "timing": writer.timing,
        "branches": writer.branches,
    }
    if cfg["output"]["plot"]:
        from .plotting import plot_all

        plot_all(out, x=cfg["output"]["plot_x"], y=cfg["output"]["plot_y"])
    return summary


def probe_monitors(cont: Continuer, start) -> None:
    """Evaluate every monitor (the labels-only ones too) at the start point: one that raises
    stops the run before any step, with its name and where it failed (a
    :class:`~rodcont.problems.UserCodeError`), instead of a warning at every point and a
    column of NaN."""
    sol = cont.solution(start)
    for m in cont.coll.bvp.monitors:
        value = m.fn(sol)
        try:
            float(value)
        except (TypeError, ValueError) as e:
            raise UserCodeError(f"monitor {m.name!r} (at the start point)", e) from None


def _switch(cfg: dict, run_: Run, branches) -> None:
    sw = cfg["continuation"]["switch"]
    if not sw["at"]:
        return
    switch = SwitchSettings(
        ds=None if sw["ds"] is None else float(sw["ds"]),
        ds_max=None if sw["ds_max"] is None else float(sw["ds_max"]),
        max_steps=sw["max_steps"],
        bounds={k: (float(v[0]), float(v[1])) for k, v in sw["bounds"].items()} or None,
        side="both" if sw["both_directions"] else sw["side"],
    )
    special = {p.label: (p, b) for b in branches for p in b.special}
    owner = {id(b): c for b, c in run_.continuers}  # the Continuer of each branch
    for label in sw["at"]:
        if label not in special:
            raise ConfigError(
                f"continuation.switch.at: no point labelled {label!r} (found {sorted(special)})"
            )
        bp, br = special[label]
        if bp.type != "BP":
            raise ConfigError(f"continuation.switch.at: {label} is a {bp.type}, not a branch point")
        run_.switch(owner[id(br)], bp, settings=switch)


def _two_parameter(cfg: dict, run_: Run) -> None:
    """Each ``continuation.two_parameter`` entry: the located fold or branch point ``at``
    continued in a second ``parameter`` (:mod:`rodcont.twopar`), a branch of the run."""
    from . import twopar

    special = {p.label: (p, b) for b, _ in run_.continuers for p in b.special}
    owner = {id(b): c for b, c in run_.continuers}
    for i, e in enumerate(cfg["continuation"]["two_parameter"]):
        key = f"continuation.two_parameter[{i}]"
        if e["at"] not in special:
            raise ConfigError(f"{key}.at: no point labelled {e['at']!r} (found {sorted(special)})")
        pt, br = special[e["at"]]
        if pt.type not in ("LP", "BP"):
            raise ConfigError(
                f"{key}.at: {e['at']} is a {pt.type}; a fold (LP) or a branch "
                "point (BP) can be continued"
            )
        cont = owner[id(br)]
        first = cont.set.parameter
        if e["parameter"] not in cont.coll.param_names or e["parameter"] in cont.coll.free:
            raise ConfigError(
                f"{key}.parameter: {e['parameter']!r} must be a fixed parameter "
                f"of the problem (fixed: "
                f"{[n for n in cont.coll.param_names if n not in cont.coll.free]})"
            )
        ext = twopar.singular_point_bvp(cont.coll.bvp, first, cont.coll.free[1:])
        twopar.start_guess(cont, pt, ext)
        st = Settings(
            e["parameter"],
            ds=float(e.get("ds", cont.set.ds)) * float(e.get("direction", 1)),
            ds_min=cont.set.ds_min,
            ds_max=float(e.get("ds_max", cont.set.ds_max)),
            max_steps=int(e.get("max_steps", cont.set.max_steps)),
            bounds={k: (float(v[0]), float(v[1])) for k, v in (e.get("bounds") or {}).items()},
            theta=cont.set.theta,
            adapt_every=cont.set.adapt_every,
            error_tolerance=cont.set.error_tolerance,
            locate_tolerance=cont.set.locate_tolerance,
            chord=cont.set.chord,
        )
        c2 = run_.continuer(ext, st)
        start = c2.start(
            initial_guess(c2.coll, ext, cont.mesh if len(cont.mesh) == len(c2.mesh) else c2.mesh),
            direction=np.sign(st.ds),
        )
        branches = run_.follow(c2, start, parent=e["at"], label_start=False)
        run_.writer.set_branch_info(
            branches[0], continues=e["at"], parameters=[e["parameter"], first]
        )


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
        raise ConfigError(
            f"continuation.restart: {path} has {len(d['u'])} unknowns, this "
            f"discretisation {cont.coll.size} (same ntst/ncol/free needed)"
        )
    t = np.array(d["tangent"]) * (1 if cont.set.ds > 0 else -1)
    return cont.point(np.array(d["u"]), d["mesh"], t)
