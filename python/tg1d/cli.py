"""The command line: ``tg1d demo [--bifurcation] [--json] [--out DIR]``, ``tg1d run CONFIG.toml``
(one vessel or a network) and ``tg1d run MODEL.yaml [--periodic]`` (an openBF network, for given
cycles or to its periodic state).

Results go to stdout (a table, or one JSON object with ``--json``); progress goes to stderr.
Files go to ``--out DIR`` or the configuration's ``[output] dir`` in the current directory; an
existing output is overwritten only with ``--force``, never through a symlink, and every check
(files, outputs, options) runs before the work (the rules: :mod:`tg1d._files`).
Exit status: 0 done, 1 an error, 2 bad usage, 3 ``--periodic`` stopped at ``--max-cycles``
before the periodic state (the outputs are written all the same), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from . import _files, _tg1d
from ._tg1d import Tg1dError

__all__ = ["main"]

#: keys of a demo row in the JSON output, in order (extra keys follow)
ROW_KEYS = ("sections", "instants", "beta_estim", "J_rel", "explained", "J_fine", "nit", "nfev")

#: the figures of ``tg1d demo`` (tg1d.plots.demo_figures)
DEMO_FIGURES = ("fig4_area_along_z.png", "fig5_flux_along_z.png", "fig6_midvessel_over_time.png",
                "fig7_pressure_along_z.png")


def _say(msg: str) -> None:
    print(f"tg1d: {msg}", file=sys.stderr, flush=True)


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def _demo_row(r: Dict[str, Any]) -> Dict[str, Any]:
    out = {k: r[k] for k in ROW_KEYS}
    out.update({k: v for k, v in r.items() if k not in out})
    return out


def cmd_demo(args: argparse.Namespace) -> int:
    from .study import format_table, run_study

    if args.bifurcation:
        return cmd_demo_bifurcation(args)
    args.start = _tg1d.BETA_START if args.start is None else args.start
    args.noise = 0.0 if args.noise is None else args.noise
    args.seed = 0 if args.seed is None else args.seed
    from . import plots

    figures = not args.no_figures and plots.available()
    out = _files.prepare_out(Path(args.out), "--out", ("demo.json", "table.txt")
                             + (DEMO_FIGURES if figures else ()), args.force)
    t0 = time.perf_counter()
    study = run_study(noise=args.noise, seed=args.seed, start=args.start, progress=_say)
    rows = [_demo_row(r) for r in study["rows"]]
    doc = {"rows": rows, "beta_true": study["beta_true"]}
    _files.write_text(out / "demo.json", json.dumps(_jsonable(doc), indent=1), args.force)
    table = format_table(rows, study["beta_true"])
    _files.write_text(out / "table.txt", table + "\n", args.force)
    if args.json:
        print(json.dumps(_jsonable(doc)))
    else:
        print(f"SPEC section 7: beta estimated from {args.start:g} (noise {args.noise:g})")
        print(table)
    if args.no_figures:
        _say("figures skipped (--no-figures)")
    else:
        if not figures:
            _say("matplotlib is not installed: figures skipped (pip install 'tg1d[plot]')")
        else:
            _say("figures ...")
            truth = study["truth"]
            every = 10 * truth.refine  # one state every 1e-4 s
            truth_sim = truth.problem().simulate(every=every)
            est_sim = study["results"][0].problem.simulate(every=10)
            prior_sim = truth.estimation_problem(_tg1d.BETA_PRIOR).simulate(every=10)
            paths = plots.demo_figures(
                truth_sim, est_sim, prior_sim, out,
                labels=("truth", "estimate (33 x 100)", f"a priori beta = {_tg1d.BETA_PRIOR:g}"),
            )
            for p in paths:
                _say(f"wrote {p}")
    _say(f"done in {time.perf_counter() - t0:.1f} s; outputs in {out}")
    return 0


def bifurcation_table(res: Dict[str, Any]) -> str:
    """The demo's table: tg1d and the benchmark's FV scheme against 3-D at the three sites."""
    names = {"aorta_mid": "aorta midpoint", "junction": "junction", "iliac_mid": "iliac midpoint"}
    lines = [f"{'site':<16}{'P RMS %':>9}{'FV':>8}{'Q RMS % of max':>16}{'FV':>8}{'P max %':>9}{'Q max %':>9}"]
    for s, e in res["errors"].items():
        fv = res["fv"][s]
        lines.append(f"{names[s]:<16}{e['P_rms']:>9.3f}{fv['P_rms']:>8.3f}{e['Q_rms']:>16.3f}{fv['Q_rms']:>8.3f}"
                     f"{e['P_max']:>9.3f}{e['Q_max']:>9.3f}")
    return "\n".join(lines)


def cmd_demo_bifurcation(args: argparse.Namespace) -> int:
    """``tg1d demo --bifurcation``: Boileau et al. 2015 test 4 against 3-D (tg1d.bifurcation)."""
    from . import bifurcation

    for opt in ("start", "noise", "seed"):
        if getattr(args, opt) is not None:
            raise _tg1d.InputError(f"invalid input `--{opt}`: belongs to the SPEC section 7 demo, not to --bifurcation "
                                   "-- remove it")
    from . import plots

    figures = not args.no_figures and plots.available()
    out = _files.prepare_out(Path(args.out), "--out", ("bifurcation.json", "bifurcation.txt", "bifurcation_cycle.npz")
                             + (("bifurcation.png",) if figures else ()), args.force)
    t0 = time.perf_counter()
    _say("Boileau et al. 2015 test 4 (aortic bifurcation): cycles to the periodic state ...")
    res = bifurcation.run(progress=_say)
    doc = {
        "case": "boileau2015_aortic_bifurcation",
        "sites": {s: {"tg1d": res["errors"][s], "fv": res["fv"][s]} for s in res["errors"]},
        "cycles": res["cycles"], "converged": res["converged"], "last_change": res["changes"][-1],
        "extrapolations": res["extrapolations"], "h": res["h"], "dt": res["dt"],
        "n_elements": res["n_elements"],
    }
    _files.write_text(out / "bifurcation.json", json.dumps(_jsonable(doc), indent=1), args.force)
    table = bifurcation_table(res)
    _files.write_text(out / "bifurcation.txt", table + "\n", args.force)
    _files.savez(out / "bifurcation_cycle.npz", args.force, t=res["t"],
             **{f"{s}.{k}": v for s in res["model"] for k, v in zip(("P_kPa", "Q_ml_s"), res["model"][s])},
             **{f"{s}.{k}_3d": v for s in res["ref"] for k, v in zip(("P_kPa", "Q_ml_s"), res["ref"][s])})
    if args.json:
        print(json.dumps(_jsonable(doc)))
    else:
        print(f"Boileau et al. 2015 test 4, aortic bifurcation: tg1d (h = {res['h'] * 10:g} mm, dt = {res['dt'] * 1e3:g} ms, "
              f"periodic after {res['cycles']} cycles) and the benchmark's FV scheme against 3-D")
        print(table)
    if args.no_figures:
        _say("figures skipped (--no-figures)")
    else:
        if not figures:
            _say("matplotlib is not installed: figures skipped (pip install 'tg1d[plot]')")
        else:
            _say(f"wrote {bifurcation.figure(res, out / 'bifurcation.png')}")
    _say(f"done in {time.perf_counter() - t0:.1f} s; outputs in {out}")
    return 0


def _network_figure(sim, sites, path: Path) -> Path:
    """Pressure (mmHg) and flux at the midpoint of each named vessel over the run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_p, ax_q) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name in sites:
        v = sim[name]
        mid = v.z.size // 2
        ax_p.plot(sim.t, v.pressure[:, mid] / 1333.22, label=name)
        ax_q.plot(sim.t, v.flux[:, mid], label=name)
    ax_p.set_ylabel("pressure at the midpoint (mmHg)")
    ax_q.set_ylabel("flux at the midpoint (cm$^3$/s)")
    ax_q.set_xlabel("t (s)")
    ax_p.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    _files.savefig(fig, path, 120)
    plt.close(fig)
    return path


def _network_outputs(sim, net, sites, out: Path, summary: Dict[str, Any], save: bool = True,
                     figures: bool = True, force: bool = False) -> None:
    """Per-vessel arrays (``simulation.npz``: ``t`` and ``<vessel>.z/area/flux/pressure``) and the
    figure at the sites' midpoints; their paths appended to ``summary["outputs"]``."""
    outputs = summary["outputs"]
    if save:
        arrays = {"t": sim.t}
        for name in net.names:
            v = sim[name]
            arrays[f"{name}.z"] = v.z
            arrays[f"{name}.area"] = v.area
            arrays[f"{name}.flux"] = v.flux
            arrays[f"{name}.pressure"] = v.pressure
        p = out / "simulation.npz"
        _files.savez(p, force, **arrays)
        outputs.append(str(p))
    if figures:
        from . import plots

        if plots.available():
            outputs.append(str(_network_figure(sim, sites, out / "sites.png")))
        else:
            _say("matplotlib is not installed: figures skipped (pip install 'tg1d[plot]')")


def _finish(args: argparse.Namespace, out: Path, summary: Dict[str, Any], t0: float) -> int:
    _files.write_text(out / "summary.json", json.dumps(_jsonable(summary), indent=1), args.force)
    summary["outputs"].append(str(out / "summary.json"))
    if args.json:
        print(json.dumps(_jsonable(summary)))
    else:
        if "estimate" in summary:
            e = summary["estimate"]
            print(f"estimate: {e['message']} (success {e['success']}, {e['nit']} iterations, {e['nfev']} evaluations)")
            for k, v in e["params"].items():
                print(f"  {k} = {v}")
            print(f"  J_rel = {e['J_rel']:.3e}, 1 - sqrt(J_rel) = {e['explained']:.6f}")
        elif "start" in summary:
            print(f"misfit: J = {summary['start']['J']:.6e}, J_rel = {summary['start']['J_rel']:.3e}")
        for p in summary["outputs"]:
            print(f"wrote {p}")
    _say(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


def _out_dir(args: argparse.Namespace, default: Path, names: List[str]) -> Path:
    """The output directory checked and made, before any work: ``--out`` (any directory, not a
    symlink) or the configuration's (inside the current directory, no symlink on the way); no
    output in it exists unless ``--force``."""
    if args.out:
        return _files.prepare_out(Path(args.out), "--out", names, args.force)
    return _files.prepare_out(default, "output.dir", names, args.force, inside_cwd=True)


def _figures_wanted(flag: bool) -> bool:
    from . import plots

    return flag and plots.available()


def _save_result(res, out: Path, force: bool) -> List[str]:
    base = out / "result"
    for suffix in (".json", ".npz"):
        _files.check_target(base.with_suffix(suffix), force)
    return [str(p) for p in res.save(base)]


def _initial_from(path: str, net) -> Dict[str, Any]:
    """A network's initial state from an ``.npz`` of ``<name>.area`` / ``<name>.flux`` arrays
    (``periodic_state.npz`` of ``tg1d run --periodic``)."""
    data = _files.load_npz(path, "--initial")
    init = {}
    for name in net.names:
        if f"{name}.area" not in data or f"{name}.flux" not in data:
            raise _tg1d.InputError(f"invalid input `--initial`: {path} has no state of vessel '{name}' "
                                   f"({name}.area, {name}.flux) -- it is not of this model")
        init[name] = (data[f"{name}.area"], data[f"{name}.flux"])
    return init


def _periodic_summary(res, out: Path, summary: Dict[str, Any], force: bool = False) -> None:
    """``periodic_state.npz`` (the state to restart from) and the report into the summary."""
    p = out / "periodic_state.npz"
    state = {}
    for name, (a, q) in res.initial.items():
        state[f"{name}.area"] = a
        state[f"{name}.flux"] = q
    _files.savez(p, force, **state)
    summary["outputs"].append(str(p))
    rows = []
    for name, r in res.report.items():
        row = {"vessel": name}
        row.update({k: v for k, v in r.items() if k != "history"})
        row["history_dp_max_mmhg"] = r["history"]["dp_max_mmhg"]
        rows.append(row)
    summary["periodic"] = {
        "converged": res.converged, "status": res.status, "cycles": res.cycles,
        "message": res.message, "tol_mmhg": res.tol_mmhg, "rtol": res.rtol,
        "period": res.period, "steps_per_cycle": res.steps_per_cycle, "every": res.every,
        "seconds": res.seconds, "cycle_seconds": res.cycle_seconds,
        "limiting": res.limiting, "slowest": res.slowest, "vessels": rows,
    }


def cmd_run_network(args: argparse.Namespace) -> int:
    """``tg1d run MODEL.yaml``: an openBF network, simulated (or run to its periodic state with
    ``--periodic``); per-vessel results and a figure."""
    t0 = time.perf_counter()
    if args.periodic and args.cycles is not None:
        raise _tg1d.InputError("invalid input `--cycles`: --periodic runs as many cycles as the periodic "
                               "state needs -- give --max-cycles instead")
    _files.read_bytes(args.config, "config", _files.CONFIG_LIMIT)  # a regular file of bounded size
    problem = _tg1d.load_openbf(args.config, dt=args.dt, n_cycles=1 if args.periodic else args.cycles)
    net = problem.network
    if args.initial:
        problem = _tg1d.Problem(net, dt=problem.dt, n_steps=problem.n_steps,
                                initial=_initial_from(args.initial, net))
    sites = args.sites.split(",") if args.sites else net.names[: min(8, len(net))]
    for s in sites:
        if s not in net.names:
            raise _tg1d.InputError(f"invalid input `--sites`: '{s}' is no vessel of the model")
    names = ["simulation.npz", "summary.json"] + (["sites.png"] if _figures_wanted(True) else []) \
        + (["periodic_state.npz"] if args.periodic else [])
    out = _out_dir(args, Path("tg1d-run-out"), names)
    _say(f"{args.config}: {len(net)} vessels, {len(net.junctions)} junctions, dt = {problem.dt:.3e} s, "
         + (f"{problem.n_steps} steps per cycle, to the periodic state" if args.periodic
            else f"{problem.n_steps} steps ({problem.t_end:.3f} s)"))
    summary: Dict[str, Any] = {"model": str(args.config), "vessels": net.names, "dt": problem.dt,
                               "n_steps": problem.n_steps, "outputs": []}
    if not args.periodic:
        every = args.every if args.every else max(1, problem.n_steps // 2000)
        sim = problem.simulate(every=every)
        _network_outputs(sim, net, sites, out, summary, force=args.force)
        return _finish(args, out, summary, t0)
    res = problem.periodic(tol_mmhg=args.tol_mmhg, rtol=args.rtol, max_cycles=args.max_cycles,
                           every=args.every, progress=True)
    _network_outputs(res.simulation, net, sites, out, summary, force=args.force)
    _periodic_summary(res, out, summary, force=args.force)
    if not args.json:
        print(res.table(limit=20), end="")
    rc = _finish(args, out, summary, t0)
    if not res.converged:
        _say(f"no periodic state: {res.message}")
        return 3
    return rc


#: the core's cap on a kept trajectory (tg1d_core::forward::MAX_TRAJECTORY_BYTES)
MAX_TRAJECTORY_BYTES = 8 * (1 << 30)


def _check_every(cfg, problem) -> int:
    """``[output] simulate_every`` checked by the core's rule before any work (the fit, the first
    misfit): the kept trajectory, ``n_keep x nodes x 16`` bytes, within the core's 8 GiB."""
    every = int(cfg.output.get("simulate_every", 10))
    n = problem.n_steps
    n_keep = n // every + 1 + (1 if n % every else 0)
    net = problem.network
    nodes = sum(v.z.size for v in net.vessels.values()) if net is not None else problem.vessel.z.size
    need = n_keep * nodes * 16
    if need > MAX_TRAJECTORY_BYTES:
        raise _tg1d.InputError(f"invalid input `output.simulate_every` in {cfg.path}: keeping {n_keep} states of "
                               f"{nodes} nodes needs {need / (1 << 30):.1f} GiB, more than the 8 GiB a simulation "
                               "may keep -- give a larger simulate_every")
    return every


def _estimate_summary(res) -> Dict[str, Any]:
    return {
        "params": _jsonable(res.params),
        "J": res.J,
        "J_rel": res.J_rel,
        "explained": res.explained,
        "nit": res.nit,
        "nfev": res.nfev,
        "njev": res.njev,
        "success": res.success,
        "status": res.status,
        "message": res.message,
    }


def _progress(r) -> None:
    _say(f"  iteration {r.nit}: J = {r.fun:.6e}, " + ", ".join(
        f"{k} = {np.array2string(np.asarray(v), precision=6, threshold=4)}" for k, v in r.params.items()))


def cmd_run_netconfig(args: argparse.Namespace, cfg) -> int:
    """``tg1d run CONFIG.toml`` for a network configuration (tg1d.netconfig): simulate, or
    estimate and simulate the estimate; per-vessel arrays, the sites figure, the result."""
    from ._result import estimate

    for opt in ("dt", "cycles", "every", "sites"):
        if getattr(args, opt) is not None:
            raise _tg1d.InputError(f"invalid input `--{opt}`: is an option for openBF models -- set it in the "
                                   f"configuration file instead ([time], [output])")
    t0 = time.perf_counter()
    problem = cfg.build_problem()
    obs = cfg.build_observations()
    net = problem.network
    kw = cfg.estimate_kwargs()
    every = _check_every(cfg, problem)
    save = cfg.output.get("save_simulation", True)
    figures = _figures_wanted(cfg.output.get("figures", True))
    names = (["simulation.npz"] if save else []) + (["sites.png"] if figures else []) \
        + (["result.json", "result.npz"] if kw is not None else []) + ["summary.json"]
    out = _out_dir(args, cfg.out_dir, names)
    _say(f"{args.config}: {len(net)} vessels, {len(net.junctions)} junctions, dt = {problem.dt:.3e} s, "
         f"{problem.n_steps} steps")
    summary: Dict[str, Any] = {"config": str(args.config), "vessels": net.names, "outputs": []}
    fitted = problem
    if obs is not None:
        m = problem.misfit(obs)
        summary["start"] = {"J": m.J, "J_rel": m.J_rel, "explained": m.explained}
        _say(f"observations on {', '.join(o.vessel for o in obs)}; at the start J_rel = {m.J_rel:.3e}")
    if kw is not None:
        _say(f"estimating {', '.join(kw['params'])} ...")
        res = estimate(problem, obs, callback=_progress, **kw)
        fitted = res.problem
        summary["outputs"] += _save_result(res, out, args.force)
        summary["estimate"] = _estimate_summary(res)
    sim = fitted.simulate(every=every)
    _network_outputs(sim, net, cfg.sites, out, summary, save=save, figures=cfg.output.get("figures", True),
                     force=args.force)
    return _finish(args, out, summary, t0)


def cmd_run(args: argparse.Namespace) -> int:
    from . import config as cfgmod
    from ._result import estimate

    if str(args.config).endswith((".yaml", ".yml")):
        return cmd_run_network(args)
    for flag, given in (("--periodic", args.periodic), ("--initial", args.initial)):
        if given:
            raise _tg1d.InputError(f"invalid input `{flag}`: is for openBF models (.yaml / .yml)")
    t0 = time.perf_counter()
    cfg = cfgmod.load(args.config)
    if getattr(cfg, "is_network", False):
        return cmd_run_netconfig(args, cfg)
    problem = cfg.build_problem()
    obs = cfg.build_observations()
    kw = cfg.estimate_kwargs()
    every = _check_every(cfg, problem)
    save = cfg.output.get("save_simulation", True)
    figures = obs is not None and _figures_wanted(cfg.output.get("figures", True))
    names = (["result.json", "result.npz"] if kw is not None else []) + (["simulation.npz"] if save else []) \
        + (["fit_at_sections.png"] if figures else []) + ["summary.json"]
    out = _out_dir(args, cfg.out_dir, names)
    _say(f"{args.config}: {problem!r}")
    summary: Dict[str, Any] = {"config": str(args.config), "outputs": []}
    fitted = problem
    if obs is not None:
        m = problem.misfit(obs)
        summary["start"] = {"J": m.J, "J_rel": m.J_rel, "explained": m.explained}
        _say(f"observations: {obs!r}; at the start J_rel = {m.J_rel:.3e}")
    if kw is not None:
        assert obs is not None  # the config reader requires [observations] for [estimate]
        _say(f"estimating {', '.join(kw['params'])} ...")
        res = estimate(problem, obs, callback=_progress, scan_progress=True, **kw)
        fitted = res.problem
        summary["outputs"] += _save_result(res, out, args.force)
        summary["estimate"] = _estimate_summary(res)
    sim = fitted.simulate(every=every)
    if save:
        p = out / "simulation.npz"
        _files.savez(p, args.force, t=sim.t, z=sim.z, area=sim.area, flux=sim.flux, pressure=sim.pressure)
        summary["outputs"].append(str(p))
    if cfg.output.get("figures", True) and obs is not None:
        from . import plots

        if plots.available():
            start_sim = problem.simulate(every=every) if kw is not None else None
            summary["outputs"] += [str(p) for p in plots.fit_figures(obs, sim, out, start_sim=start_sim)]
        else:
            _say("matplotlib is not installed: figures skipped (pip install 'tg1d[plot]')")
    return _finish(args, out, summary, t0)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="tg1d", description="1-D blood flow: simulation, adjoint, estimation")
    ap.add_argument("--version", action="version", version=f"tg1d {_tg1d.__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    d = sub.add_parser("demo", help="the study of SPEC section 7 (the paper's tables 1-2 and figures 4-7), "
                                    "or with --bifurcation the aortic bifurcation of Boileau et al. 2015 against 3-D")
    d.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    d.add_argument("--out", default="tg1d-demo-out", help="directory for the figures (default: tg1d-demo-out)")
    d.add_argument("--bifurcation", action="store_true",
                   help="the aortic bifurcation (Boileau et al. 2015 test 4) to its periodic state, against 3-D")
    d.add_argument("--start", type=float, default=None, help="starting beta (default 2.5e5)")
    d.add_argument("--noise", type=float, default=None, help="noise level, a fraction of the range (0.01 = 1%%)")
    d.add_argument("--seed", type=int, default=None, help="seed of the noise (default 0)")
    d.add_argument("--no-figures", action="store_true", help="skip the figures")
    d.add_argument("--force", action="store_true", help="overwrite outputs that exist (never through a symlink)")
    d.set_defaults(func=cmd_demo)
    r = sub.add_parser("run", help="simulate / estimate as a TOML configuration says, or simulate an openBF model")
    r.add_argument("config", help="the TOML file (one vessel: tg1d/examples/spec7.toml; a network: "
                                  "tg1d/examples/bifurcation.toml), or an openBF model (.yaml / .yml)")
    r.add_argument("--dt", type=float, default=None, help="openBF models: time step (default: stable, from the CFL limit)")
    r.add_argument("--cycles", type=int, default=None, help="openBF models: cardiac cycles (default: the file's)")
    r.add_argument("--every", type=int, default=None,
                   help="openBF models: keep every k-th step (default: about 2000 kept; with --periodic about 100 per cycle)")
    r.add_argument("--sites", default=None, help="openBF models: vessels to plot, comma separated (default: the first 8)")
    r.add_argument("--periodic", action="store_true",
                   help="openBF models: run cycle after cycle to the periodic state (a progress line per cycle; "
                        "exit status 3 if --max-cycles comes first); writes periodic_state.npz")
    r.add_argument("--tol-mmhg", type=float, default=1.0,
                   help="--periodic: max |P_k - P_k-1| over the cycle at every vessel, mmHg (default 1)")
    r.add_argument("--rtol", type=float, default=None,
                   help="--periodic: also the relative change of the state at the cycle's start (default: off)")
    r.add_argument("--max-cycles", type=int, default=50, help="--periodic: at most this many cycles (default 50)")
    r.add_argument("--initial", default=None,
                   help="openBF models: start from a periodic_state.npz a --periodic run wrote")
    r.add_argument("--json", action="store_true", help="print one JSON summary")
    r.add_argument("--out", default=None, help="output directory (default: [output] dir of the config, relative to "
                                               "the current directory; else tg1d-run-out)")
    r.add_argument("--force", action="store_true", help="overwrite outputs that exist (never through a symlink)")
    r.set_defaults(func=cmd_run)
    return ap


def main(argv: Optional[List[str]] = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if not getattr(args, "command", None):
        ap.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except Tg1dError as e:
        print(f"tg1d: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("tg1d: interrupted", file=sys.stderr)
        return 130
    except MemoryError as e:  # the core's names what and how much, with its fix
        text = str(e) if str(e).startswith("out of memory") else \
            f"out of memory{': ' + str(e) if str(e) else ''} -- give a smaller problem or free memory"
        print(f"tg1d: error: {text}", file=sys.stderr)
        return 1
    except RecursionError:
        print("tg1d: error: an input is nested too deep to read (RecursionError)", file=sys.stderr)
        return 1
    except UnicodeDecodeError as e:
        print(f"tg1d: error: a file is not UTF-8 text (byte {e.start}: {e.reason}) -- give a text file",
              file=sys.stderr)
        return 1
    except OSError as e:  # PermissionError, FileExistsError, ENAMETOOLONG, ...
        name = f"{e.filename}: " if e.filename is not None else ""
        print(f"tg1d: error: {name}{_files.os_error_message(e)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
