"""The network form of the TOML configuration read by ``tg1d run CONFIG.toml``.

A configuration with ``[vessels.<name>]`` tables (instead of ``[vessel]``) describes a network
(docs/model.md section 9). Every table is checked, and the network, the problem and the
observations are built, before any work starts; every error is a :class:`ConfigError` naming the
file and the key. Data paths are relative to the config file; ``[output] dir`` is relative to the
current directory (never absolute, no ``..``). A complete example ships with the
package: ``tg1d/examples/bifurcation.toml``.

::

    [vessels.aorta]             # one table per vessel, keys as [vessel] (tg1d.Vessel)
    length = 8.6
    n_elements = 42             # or nodes = [...]; start = ... (default 0)
    area0 = 2.3235              # float or list (N+1 values)
    beta0 = 8.0e5               # or beta = ...
    beta1 = 0.5                 # optional: alpha, friction, density, external_pressure, wall_viscosity
    [vessels.iliac_L]
    ...

    [[junctions]]               # one per junction (none for a single vessel)
    parents = ["aorta"]         # vessels whose z = L meets the junction
    children = ["iliac_L", "iliac_R"]   # vessels whose z = 0 meets it
    pressure = "total"          # optional: "total" (default) or "static"

    [inlets.aorta]              # the condition at z = 0 of each vessel that starts at no junction,
    type = "flux"               # keys as [inlet]: flux | pressure | area | nonreflecting
    file = "inflow.csv"
    periodic = true

    [outlets.iliac_L]           # the condition at z = L of each vessel that ends at none, keys as
    type = "windkessel"         # [outlet]: also type = "reflection" with rt = ... in [-1, 1]
    r1 = 681.23
    c = 3.6664e-5
    r2 = 31013.0

    [time]                      # as for one vessel
    dt = 1e-4
    n_steps = 11000

    [[observations]]            # optional, one per measured vessel
    vessel = "aorta"
    file = "obs_aorta.csv"      # columns t, z, area, flux[, pressure] (z along that vessel)
    weight_flux = 1.0           # weight_area, weight_flux, weight_pressure

    [estimate]                  # optional (needs observations); options as for one vessel
    max_iter = 50
    [estimate.params]           # "<vessel>.<name>" = [lo, hi] ...
    "iliac_L.r2" = [1e3, 1e5]
    "kids=iliac_L.beta0+iliac_R.beta0" = [0.5, 2.0]   # one factor shared by several inputs
    iliac_R.r2 = [1e3, 1e5]     # ... or the same as a dotted key
    [estimate.x0]               # optional starts, the same names
    "iliac_L.r2" = 2e4

    [output]                    # optional: dir, figures, simulate_every, save_simulation, and
    sites = ["aorta", "iliac_L"]    # the vessels whose midpoints are plotted (default: the first 8)
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from . import _tg1d
from .config import (
    ConfigError,
    _bound,
    _check_keys,
    _err,
    _estimate,
    _observations,
    _output,
    _SECTIONS,
    _series,
    _time,
    _vessel,
    build_condition,
    build_observations,
    out_dir,
)

__all__ = ["NetConfig", "parse_network"]

_NET_SECTIONS = ("vessels", "junctions", "inlets", "outlets", "time", "observations", "estimate", "output")
_JUNCTION_KEYS = ("parents", "children", "pressure")
_NET_OBS_KEYS = ("vessel",) + _SECTIONS["observations"]
_NET_OUTPUT_KEYS = _SECTIONS["output"] + ("sites",)


@dataclass
class NetConfig:
    """A validated network configuration, its problem and observations already built."""

    path: Path
    vessels: Dict[str, Dict[str, Any]]
    junctions: List[Dict[str, Any]]
    inlets: Dict[str, Dict[str, Any]]
    outlets: Dict[str, Dict[str, Any]]
    time: Dict[str, Any]
    observations: Optional[List[Dict[str, Any]]] = None
    estimate: Optional[Dict[str, Any]] = None
    output: Dict[str, Any] = field(default_factory=dict)
    problem: Any = None
    obs: Optional[List[Any]] = None

    is_network = True

    def build_problem(self) -> "_tg1d.Problem":
        return self.problem

    def build_observations(self) -> Optional[List["_tg1d.Observations"]]:
        return self.obs

    def estimate_kwargs(self) -> Optional[Dict[str, Any]]:
        if self.estimate is None:
            return None
        e = dict(self.estimate)
        params = {k: tuple(_bound(x) for x in v) for k, v in e.pop("params").items()}
        kw: Dict[str, Any] = {"params": params}
        if "x0" in e:
            kw["x0"] = {k: (np.asarray(v, float) if isinstance(v, list) else v) for k, v in e.pop("x0").items()}
        if "regularization" in e:
            r = e.pop("regularization")
            kw["regularization"] = None if (isinstance(r, str) and r.lower() == "none") else (
                tuple(r) if isinstance(r, list) else r)
        kw.update(e)
        return kw

    @property
    def sites(self) -> List[str]:
        return list(self.output.get("sites", list(self.vessels)[:8]))

    @property
    def out_dir(self) -> Path:
        """``[output] dir``, relative to the current directory (default ``tg1d-run-out``)."""
        return out_dir(self.path, self.output)


def _name_list(path: Path, key: str, v: Any, vessels: Dict[str, Any]) -> List[str]:
    if v is None:
        return []
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise _err(path, key, f"must be a list of vessel names, e.g. [\"{next(iter(vessels))}\"]; got {v!r}")
    for i, name in enumerate(v):
        _known_vessel(path, f"{key}[{i}]", name, vessels)
    return v


def _known_vessel(path: Path, key: str, name: Any, vessels: Dict[str, Any]) -> None:
    if not isinstance(name, str):
        raise _err(path, key, f"must be a vessel name (a string); got {name!r}")
    if name not in vessels:
        close = difflib.get_close_matches(str(name), list(vessels), n=1)
        hint = f" -- did you mean '{close[0]}'?" if close else ""
        raise _err(path, key, f"'{name}' is no vessel of [vessels]{hint} (vessels: {', '.join(vessels)})")


def _flatten(path: Path, key: str, table: Any) -> Dict[str, Any]:
    """``"v.name" = x`` and the dotted ``v.name = x`` (a nested table in TOML) as one dict."""
    if not isinstance(table, dict):
        raise _err(path, key, "must be a table \"<vessel>.<name>\" = ...")
    out: Dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, dict):
            for n, x in v.items():
                if isinstance(x, dict):
                    raise _err(path, f"{key}.{k}.{n}", "is nested too deep -- write \"<vessel>.<name>\" = [lo, hi]")
                out[f"{k}.{n}"] = x
        else:
            out[k] = v
    return out


def _net_param_name(vessels: Dict[str, Any]):
    def check(path: Path, key: str, name: str) -> None:
        if "=" in name:
            # a shared factor "<label>=<vessel>.<name>+..." (tg1d.factor): each member checked
            for m in name.split("=", 1)[1].split("+"):
                check(path, key, m.strip())
            return
        vessel, dot, pname = name.rpartition(".")
        if not dot:
            raise _err(path, key, f"a network parameter is named \"<vessel>.<name>\", e.g. \"{next(iter(vessels))}.beta0\"")
        _known_vessel(path, key, vessel, vessels)
        if pname not in _tg1d.PARAM_NAMES:
            close = difflib.get_close_matches(pname, _tg1d.PARAM_NAMES, n=1)
            hint = f" -- did you mean `{vessel}.{close[0]}`?" if close else ""
            raise _err(path, key, f"unknown parameter '{pname}'{hint} (known: {', '.join(_tg1d.PARAM_NAMES)})")

    return check


def _wrap(path: Path, key: str, e: Exception, fix: str) -> ConfigError:
    return _err(path, key, f"{e} -- {fix}")


def parse_network(doc: Dict[str, Any], path: Path) -> NetConfig:
    """Validate a parsed TOML document describing a network, and build its problem and
    observations (errors: :class:`ConfigError` naming the file and the key)."""
    for s in doc:
        if s not in _NET_SECTIONS:
            close = difflib.get_close_matches(s, list(_NET_SECTIONS), n=1)
            hint = f" -- did you mean [{close[0]}]?" if close else ""
            extra = " ([vessel], [inlet] and [outlet] describe a single vessel; a network has " \
                    "[vessels.<name>], [inlets.<name>], [outlets.<name>])" if s in ("vessel", "inlet", "outlet") else ""
            raise _err(path, s, f"unknown section of a network configuration{hint}{extra} "
                                f"(known sections: {', '.join(_NET_SECTIONS)})")
    for s in ("vessels", "time"):
        if s not in doc:
            raise _err(path, s, f"section [{s}] is missing -- see tg1d/examples/bifurcation.toml")
    if not isinstance(doc["vessels"], dict) or not doc["vessels"]:
        raise _err(path, "vessels", "must hold one table per vessel: [vessels.<name>]")
    vessels: Dict[str, Dict[str, Any]] = {}
    for name, table in doc["vessels"].items():
        place = f"vessels.{name}"
        if "." in name or not name:
            raise _err(path, place, "a vessel name must be non-empty and hold no '.' (parameters are \"<vessel>.<name>\")")
        _check_keys(path, place, table, _SECTIONS["vessel"])
        vessels[name] = _vessel(path, place, dict(table))
    junctions = []
    jt = doc.get("junctions", [])
    if not isinstance(jt, list):
        raise _err(path, "junctions", "must be an array of tables: write [[junctions]] before each junction")
    for k, j in enumerate(jt):
        place = f"junctions[{k}]"
        _check_keys(path, place, j, _JUNCTION_KEYS)
        j = dict(j)
        j["parents"] = _name_list(path, f"{place}.parents", j.get("parents"), vessels)
        j["children"] = _name_list(path, f"{place}.children", j.get("children"), vessels)
        pr = j.get("pressure", "total")
        if not isinstance(pr, str) or pr.lower() not in ("total", "static"):
            raise _err(path, f"{place}.pressure", f"must be \"total\" or \"static\"; got {pr!r}")
        j["pressure"] = pr.lower()
        junctions.append(j)
    ends: Dict[str, Dict[str, Any]] = {}
    for which in ("inlets", "outlets"):
        t = doc.get(which, {})
        if not isinstance(t, dict):
            raise _err(path, which, f"must hold one table per vessel: [{which}.<name>]")
        ends[which] = {}
        for name, spec in t.items():
            place = f"{which}.{name}"
            _known_vessel(path, place, name, vessels)
            _check_keys(path, place, spec, _SECTIONS["inlet" if which == "inlets" else "outlet"])
            spec = dict(spec)
            _series(path, place, spec)
            ends[which][name] = spec
    tm = _time(path, dict(doc["time"]))
    obs_specs = None
    if "observations" in doc:
        ot = doc["observations"]
        if not isinstance(ot, list) or not ot:
            raise _err(path, "observations", "must be an array of tables: write [[observations]] with vessel = "
                                             "\"<name>\" and file = \"...\" for each measured vessel")
        obs_specs = []
        for k, o in enumerate(ot):
            place = f"observations[{k}]"
            _check_keys(path, place, o, _NET_OBS_KEYS)
            o = dict(o)
            if "vessel" not in o:
                raise _err(path, f"{place}.vessel", "is missing -- name the vessel the sections lie on")
            _known_vessel(path, f"{place}.vessel", o["vessel"], vessels)
            _observations(path, o, place)
            obs_specs.append(o)
    est = None
    if "estimate" in doc:
        if obs_specs is None:
            raise _err(path, "estimate", "needs observations -- add [[observations]] tables with data files")
        _check_keys(path, "estimate", doc["estimate"])
        est = dict(doc["estimate"])
        if "params" in est:
            est["params"] = _flatten(path, "estimate.params", est["params"])
        if "x0" in est:
            est["x0"] = _flatten(path, "estimate.x0", est["x0"])
        _estimate(path, est, _net_param_name(vessels), example="\"<vessel>.r2\" = [1e3, 1e5]")
    if "output" in doc:
        _check_keys(path, "output", doc["output"], _NET_OUTPUT_KEYS)
    out = dict(doc.get("output", {}))
    sites = out.pop("sites", None)
    out = _output(path, out)
    if sites is not None:
        out["sites"] = _name_list(path, "output.sites", sites, vessels)
    cfg = NetConfig(path=path, vessels=vessels, junctions=junctions, inlets=ends["inlets"], outlets=ends["outlets"],
                    time=tm, observations=obs_specs, estimate=est, output=out)
    _build(cfg)
    return cfg


def _build(cfg: NetConfig) -> None:
    """Build the network, the problem and the observations, and check the estimated parameters
    and the observation sites and instants against them: every error a ConfigError naming
    the file and the key, before any work."""
    path = cfg.path
    vs = {}
    for name, v in cfg.vessels.items():
        kw = {k: (np.asarray(x, dtype=float) if isinstance(x, list) else x) for k, x in v.items()}
        try:
            vs[name] = _tg1d.Vessel(**kw)
        except _tg1d.Tg1dError as e:
            raise _wrap(path, f"vessels.{name}", e, "fix this vessel's table") from None
    conds: Dict[str, Dict[str, Any]] = {}
    for which, specs in (("inlets", cfg.inlets), ("outlets", cfg.outlets)):
        conds[which] = {}
        for name, spec in specs.items():
            try:
                conds[which][name] = build_condition(spec)
            except _tg1d.Tg1dError as e:
                raise _wrap(path, f"{which}.{name}", e, "fix this condition") from None
    try:
        net = _tg1d.Network(
            vessels=vs,
            junctions=[_tg1d.Junction(parents=j["parents"], children=j["children"], pressure=j["pressure"])
                       for j in cfg.junctions],
            inlets=conds["inlets"], outlets=conds["outlets"],
        )
    except _tg1d.Tg1dError as e:
        raise _wrap(path, "network", e, "every vessel end needs exactly one of a junction ([[junctions]]) and a "
                                        "condition ([inlets.<name>] at z = 0, [outlets.<name>] at z = L)") from None
    try:
        cfg.problem = _tg1d.Problem(net, dt=cfg.time["dt"], n_steps=cfg.time["n_steps"],
                                    memory_budget=cfg.time.get("memory_budget"))
    except _tg1d.Tg1dError as e:
        raise _wrap(path, "time", e, "fix [time] or the boundary data") from None
    if cfg.observations is not None:
        t_end = cfg.time["dt"] * cfg.time["n_steps"]
        cfg.obs = []
        for k, o in enumerate(cfg.observations):
            place = f"observations[{k}]"
            z = vs[o["vessel"]].z
            if o["_z"][0] < z[0] or o["_z"][-1] > z[-1]:
                raise _err(path, f"{place}.file", f"sections z = {o['_z'][0]:g} .. {o['_z'][-1]:g} lie outside vessel "
                                                  f"'{o['vessel']}' (z = {z[0]:g} .. {z[-1]:g})")
            if o["_t"][0] < 0 or o["_t"][-1] > t_end * (1 + 1e-12):
                raise _err(path, f"{place}.file", f"instants t = {o['_t'][0]:g} .. {o['_t'][-1]:g} lie outside the run "
                                                  f"(0 .. {t_end:g} s = dt n_steps)")
            try:
                cfg.obs.append(build_observations(o, vessel=o["vessel"]))
            except _tg1d.Tg1dError as e:
                raise _wrap(path, f"{place}.file", e, "fix the data file") from None
    if cfg.estimate is not None:
        for name in cfg.estimate["params"]:
            try:
                cfg.problem.get_param(name)
            except _tg1d.Tg1dError as e:
                raise _wrap(path, f"estimate.params.{name}", e,
                            "estimate a parameter this vessel has (r1, c, r2 need a Windkessel outlet, rt a "
                            "reflection, inlet / outlet sampled data)") from None
