"""The command line: ``tg1d demo [--bifurcation] [--json] [--out DIR]``, ``tg1d run CONFIG.toml``
(one vessel or a network) and ``tg1d run MODEL.yaml`` (an openBF network).

Results go to stdout (a table, or one JSON object with ``--json``); progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from . import _tg1d
from ._tg1d import Tg1dError

__all__ = ["main"]

#: keys of a demo row in the JSON output, in order (extra keys follow)
ROW_KEYS = ("sections", "instants", "beta_estim", "J_rel", "explained", "J_fine", "nit", "nfev")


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
    t0 = time.perf_counter()
    study = run_study(noise=args.noise, seed=args.seed, start=args.start, progress=_say)
    rows = [_demo_row(r) for r in study["rows"]]
    doc = {"rows": rows, "beta_true": study["beta_true"]}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "demo.json").write_text(json.dumps(_jsonable(doc), indent=1))
    table = format_table(rows, study["beta_true"])
    (out / "table.txt").write_text(table + "\n")
    if args.json:
        print(json.dumps(_jsonable(doc)))
    else:
        print(f"SPEC section 7: beta estimated from {args.start:g} (noise {args.noise:g})")
        print(table)
    if args.no_figures:
        _say("figures skipped (--no-figures)")
    else:
        from . import plots

        if not plots.available():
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
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bifurcation.json").write_text(json.dumps(_jsonable(doc), indent=1))
    table = bifurcation_table(res)
    (out / "bifurcation.txt").write_text(table + "\n")
    np.savez(out / "bifurcation_cycle.npz", t=res["t"],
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
        from . import plots

        if not plots.available():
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
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _network_outputs(sim, net, sites, out: Path, summary: Dict[str, Any], save: bool = True,
                     figures: bool = True) -> None:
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
        np.savez(p, **arrays)
        outputs.append(str(p))
    if figures:
        from . import plots

        if plots.available():
            outputs.append(str(_network_figure(sim, sites, out / "sites.png")))
        else:
            _say("matplotlib is not installed: figures skipped (pip install 'tg1d[plot]')")


def _finish(args: argparse.Namespace, out: Path, summary: Dict[str, Any], t0: float) -> int:
    (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=1))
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


def _out_dir(given: Optional[str], default: Path) -> Path:
    out = Path(given) if given else default
    if out.exists() and not out.is_dir():
        raise _tg1d.InputError(f"invalid input `--out`: {out} exists and is not a directory")
    return out


def cmd_run_network(args: argparse.Namespace) -> int:
    """``tg1d run MODEL.yaml``: an openBF network, simulated; per-vessel results and a figure."""
    t0 = time.perf_counter()
    out = _out_dir(args.out, Path("tg1d-run-out"))
    problem = _tg1d.load_openbf(args.config, dt=args.dt, n_cycles=args.cycles)
    net = problem.network
    sites = args.sites.split(",") if args.sites else net.names[: min(8, len(net))]
    for s in sites:
        if s not in net.names:
            raise _tg1d.InputError(f"invalid input `--sites`: '{s}' is no vessel of the model")
    every = args.every if args.every else max(1, problem.n_steps // 2000)
    _say(f"{args.config}: {len(net)} vessels, {len(net.junctions)} junctions, dt = {problem.dt:.3e} s, "
         f"{problem.n_steps} steps ({problem.t_end:.3f} s)")
    out.mkdir(parents=True, exist_ok=True)
    sim = problem.simulate(every=every)
    summary: Dict[str, Any] = {"model": str(args.config), "vessels": net.names, "dt": problem.dt,
                               "n_steps": problem.n_steps, "outputs": []}
    _network_outputs(sim, net, sites, out, summary)
    return _finish(args, out, summary, t0)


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
    out = _out_dir(args.out, cfg.out_dir)
    problem = cfg.build_problem()
    obs = cfg.build_observations()
    net = problem.network
    _say(f"{args.config}: {len(net)} vessels, {len(net.junctions)} junctions, dt = {problem.dt:.3e} s, "
         f"{problem.n_steps} steps")
    out.mkdir(parents=True, exist_ok=True)
    summary: Dict[str, Any] = {"config": str(args.config), "vessels": net.names, "outputs": []}
    fitted = problem
    if obs is not None:
        m = problem.misfit(obs)
        summary["start"] = {"J": m.J, "J_rel": m.J_rel, "explained": m.explained}
        _say(f"observations on {', '.join(o.vessel for o in obs)}; at the start J_rel = {m.J_rel:.3e}")
    kw = cfg.estimate_kwargs()
    if kw is not None:
        _say(f"estimating {', '.join(kw['params'])} ...")
        res = estimate(problem, obs, callback=_progress, **kw)
        fitted = res.problem
        summary["outputs"] += [str(p) for p in res.save(out / "result")]
        summary["estimate"] = _estimate_summary(res)
    sim = fitted.simulate(every=int(cfg.output.get("simulate_every", 10)))
    _network_outputs(sim, net, cfg.sites, out, summary, save=cfg.output.get("save_simulation", True),
                     figures=cfg.output.get("figures", True))
    return _finish(args, out, summary, t0)


def cmd_run(args: argparse.Namespace) -> int:
    from . import config as cfgmod
    from ._result import estimate

    if str(args.config).endswith((".yaml", ".yml")):
        return cmd_run_network(args)
    t0 = time.perf_counter()
    cfg = cfgmod.load(args.config)
    if getattr(cfg, "is_network", False):
        return cmd_run_netconfig(args, cfg)
    out = Path(args.out) if args.out else cfg.out_dir
    out.mkdir(parents=True, exist_ok=True)
    problem = cfg.build_problem()
    obs = cfg.build_observations()
    _say(f"{args.config}: {problem!r}")
    summary: Dict[str, Any] = {"config": str(args.config), "outputs": []}
    fitted = problem
    if obs is not None:
        m = problem.misfit(obs)
        summary["start"] = {"J": m.J, "J_rel": m.J_rel, "explained": m.explained}
        _say(f"observations: {obs!r}; at the start J_rel = {m.J_rel:.3e}")
    kw = cfg.estimate_kwargs()
    if kw is not None:
        assert obs is not None  # the config reader requires [observations] for [estimate]
        names = list(kw["params"])
        _say(f"estimating {', '.join(names)} ...")
        res = estimate(problem, obs, callback=_progress, **kw)
        fitted = res.problem
        summary["outputs"] += [str(p) for p in res.save(out / "result")]
        summary["estimate"] = _estimate_summary(res)
    every = int(cfg.output.get("simulate_every", 10))
    sim = fitted.simulate(every=every)
    if cfg.output.get("save_simulation", True):
        p = out / "simulation.npz"
        np.savez(p, t=sim.t, z=sim.z, area=sim.area, flux=sim.flux, pressure=sim.pressure)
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
    d.set_defaults(func=cmd_demo)
    r = sub.add_parser("run", help="simulate / estimate as a TOML configuration says, or simulate an openBF model")
    r.add_argument("config", help="the TOML file (one vessel: tg1d/examples/spec7.toml; a network: "
                                  "tg1d/examples/bifurcation.toml), or an openBF model (.yaml / .yml)")
    r.add_argument("--dt", type=float, default=None, help="openBF models: time step (default: stable, from the CFL limit)")
    r.add_argument("--cycles", type=int, default=None, help="openBF models: cardiac cycles (default: the file's)")
    r.add_argument("--every", type=int, default=None, help="openBF models: keep every k-th step (default: about 2000 kept)")
    r.add_argument("--sites", default=None, help="openBF models: vessels to plot, comma separated (default: the first 8)")
    r.add_argument("--json", action="store_true", help="print one JSON summary")
    r.add_argument("--out", default=None, help="output directory (default: [output] dir of the config)")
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
