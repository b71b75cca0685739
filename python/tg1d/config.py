"""The TOML configuration read by ``tg1d run CONFIG.toml``.

Every error names the key and says what to change. Data paths are relative to the config file;
``[output] dir`` is relative to the *current* directory, and may be neither absolute nor climb out
with ``..`` (a configuration may come from someone else: it writes only below where you run it;
choose any directory with ``tg1d run --out DIR``). Config files are read up to 4 MiB, data files
up to 64 MiB, regular files only.
A complete example ships with the package: ``tg1d/examples/spec7.toml``.

::

    [vessel]                # as tg1d.Vessel(...)
    start = 0.5             # uniform mesh: start, length, n_elements ...
    length = 4.0
    n_elements = 128        # ... or nodes = [z0, z1, ...]
    area0 = 0.785398        # float or list (N+1 values)
    beta = 2.5e5            # or beta0 = ... (float or list) with beta1 = ...
    alpha = 1.0             # optional: alpha, friction, density, external_pressure, wall_viscosity

    [inlet]                 # type: flux | pressure | area | nonreflecting
    type = "flux"
    file = "inlet_flux.csv" # two columns t, value (a header line is allowed) ...
    # t = [...]             # ... or the samples inline
    # values = [...]
    periodic = false

    [outlet]
    type = "pressure"
    file = "outlet_pressure.csv"

    [time]
    dt = 1e-5
    n_steps = 990
    memory_budget = 100_000_000   # optional, bytes the adjoint may keep

    [observations]          # optional
    file = "observations.csv"     # long format: columns t, z, area, flux (empty = not measured)
    weight_area = 1.0
    weight_flux = 0.1

    [estimate]              # optional (needs [observations])
    max_iter = 100
    global_search = "auto"  # "auto" | "off" | points per component
    regularization = "auto" # "auto" | "none" | ["smooth", gamma] | ["identity", gamma]
    [estimate.params]       # name = [lo, hi]
    beta = [1e4, 2e6]

    [output]                # optional
    dir = "tg1d-run-out"    # relative to the current directory
    figures = true
    simulate_every = 10
"""

from __future__ import annotations

import csv
import difflib
import io
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _files, _tg1d
from ._tg1d import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python < 3.11 only
    try:
        import tomli as tomllib
    except ImportError:  # pragma: no cover
        tomllib = None  # type: ignore[assignment]

__all__ = ["ConfigError", "Config", "load", "parse", "build_condition", "build_observations"]

if TYPE_CHECKING:  # pragma: no cover
    from .netconfig import NetConfig


class ConfigError(InputError):
    """A configuration file is invalid: the message names the key and the fix."""


_SECTIONS: Dict[str, Tuple[str, ...]] = {
    "vessel": (
        "start", "length", "n_elements", "nodes", "area0", "beta", "beta0", "beta1", "alpha",
        "friction", "density", "external_pressure", "wall_viscosity",
    ),
    "inlet": ("type", "file", "t", "values", "periodic", "columns"),
    "outlet": ("type", "file", "t", "values", "periodic", "columns", "r1", "c", "r2", "p_out", "rt"),
    "time": ("dt", "n_steps", "memory_budget"),
    "observations": ("file", "weight_area", "weight_flux", "weight_pressure"),
    "estimate": ("params", "x0", "max_iter", "gtol", "ftol", "maxcor", "maxls", "global_search", "regularization"),
    "output": ("dir", "figures", "simulate_every", "save_simulation"),
}
_REQUIRED_SECTIONS = ("vessel", "inlet", "outlet", "time")
_CONDITION_TYPES = ("flux", "pressure", "area", "nonreflecting", "windkessel", "reflection")


@dataclass
class Config:
    """A validated configuration."""

    path: Path
    vessel: Dict[str, Any]
    inlet: Dict[str, Any]
    outlet: Dict[str, Any]
    time: Dict[str, Any]
    observations: Optional[Dict[str, Any]] = None
    estimate: Optional[Dict[str, Any]] = None
    output: Dict[str, Any] = field(default_factory=dict)

    # -- building the tg1d objects -------------------------------------------------------------

    def build_vessel(self) -> "_tg1d.Vessel":
        kw: Dict[str, Any] = {k: (np.asarray(v, dtype=float) if isinstance(v, list) else v) for k, v in self.vessel.items()}
        return _tg1d.Vessel(**kw)

    def _condition(self, place: str, spec: Dict[str, Any]):
        return build_condition(spec)

    def build_problem(self) -> "_tg1d.Problem":
        return _tg1d.Problem(
            self.build_vessel(),
            self._condition("inlet", self.inlet),
            self._condition("outlet", self.outlet),
            dt=self.time["dt"],
            n_steps=self.time["n_steps"],
            memory_budget=self.time.get("memory_budget"),
        )

    def build_observations(self) -> Optional["_tg1d.Observations"]:
        if self.observations is None:
            return None
        return build_observations(self.observations)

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
    def out_dir(self) -> Path:
        """``[output] dir``, relative to the current directory (default ``tg1d-run-out``)."""
        return out_dir(self.path, self.output)


def build_condition(spec: Dict[str, Any]):
    """The tg1d condition of a validated [inlet] / [outlet] table."""
    kind = spec["type"]
    if kind == "nonreflecting":
        return _tg1d.NonReflecting()
    if kind == "windkessel":
        return _tg1d.Windkessel(r1=spec["r1"], c=spec["c"], r2=spec["r2"], p_out=spec.get("p_out", 0.0))
    if kind == "reflection":
        return _tg1d.Reflection(rt=spec["rt"])
    t, v = spec["_t"], spec["_values"]
    cls = {"flux": _tg1d.Flux, "pressure": _tg1d.Pressure, "area": _tg1d.Area}[kind]
    return cls(t, v, periodic=spec.get("periodic", False))


def build_observations(o: Dict[str, Any], vessel: Optional[str] = None) -> "_tg1d.Observations":
    """The tg1d.Observations of a validated [observations] table."""
    kw: Dict[str, Any] = {}
    if o.get("_pressure") is not None:
        kw["pressure"] = o["_pressure"]
        kw["weight_pressure"] = o.get("weight_pressure", 1.0)
    if vessel is not None:
        kw["vessel"] = vessel
    return _tg1d.Observations(
        z=o["_z"], t=o["_t"], area=o["_area"], flux=o["_flux"],
        weight_area=o.get("weight_area", 1.0), weight_flux=o.get("weight_flux", 1.0), **kw,
    )


def out_dir(path: Path, output: Dict[str, Any]) -> Path:
    """The output directory of a configuration: ``[output] dir`` (default ``tg1d-run-out``),
    relative to the *current* directory, never absolute nor climbing out with ``..``."""
    return _files.check_config_dir(output.get("dir", "tg1d-run-out"), "output.dir", f" in {path}", ConfigError)


#: the words a bound may be instead of a number: no bound on that side
_NO_BOUND = ("none", "inf", "-inf", "+inf")


def _bound(x: Any) -> Any:
    if isinstance(x, str) and x.lower() in _NO_BOUND:
        return None
    return np.asarray(x, float) if isinstance(x, list) else x


# -- validation helpers ------------------------------------------------------------------------


def _err(path: Path, key: str, msg: str) -> ConfigError:
    return ConfigError(f"invalid input `{key}` in {path}: {msg}")


def _check_keys(path: Path, section: str, table: Any, known: Optional[Sequence[str]] = None) -> None:
    """``table`` is a table of known keys (``known``, default those of ``[section]``)."""
    if not isinstance(table, dict):
        raise _err(path, section, f"must be a table: write [{section}] and its keys below it")
    known = tuple(_SECTIONS[section] if known is None else known)
    for k in table:
        if k not in known:
            close = difflib.get_close_matches(k, known, n=1)
            hint = f" -- did you mean `{close[0]}`?" if close else ""
            raise _err(path, f"{section}.{k}", f"unknown key{hint} (known keys of [{section}]: {', '.join(known)})")


def _number(path: Path, key: str, v: Any, positive: bool = False, integer: bool = False) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _err(path, key, f"must be a number; got {v!r}")
    if integer and not (isinstance(v, int) or float(v).is_integer()):
        raise _err(path, key, f"must be an integer; got {v!r}")
    if not math.isfinite(v):
        raise _err(path, key, f"must be finite; got {v!r}")
    if positive and not v > 0:
        raise _err(path, key, f"must be > 0; got {v!r}")
    return int(v) if integer else v


def _number_or_list(path: Path, key: str, v: Any) -> Any:
    if isinstance(v, list):
        if not v:
            raise _err(path, key, "is an empty list -- give a number or one value per node")
        for i, x in enumerate(v):
            _number(path, f"{key}[{i}]", x)
        return v
    return _number(path, key, v)


def _read_columns(path: Path, key: str, file: Path, ncols: int, optional: int = 0) -> np.ndarray:
    """The numeric rows of a CSV file: at least ``ncols`` columns, ``optional`` more kept when
    present (missing ones NaN). A regular file of at most ``_files.DATA_LIMIT`` bytes; an error
    names the file, the line and the column, never the content."""
    where = f" in {path}"
    if file.suffix.lower() == ".npz":
        raise _err(path, key, f"{file} is an .npz file: data files are CSV text (a header line allowed) -- "
                              "write the arrays as columns, e.g. np.savetxt(name, np.column_stack([...]), "
                              "delimiter=',')")
    data = _files.read_bytes(file, key, _files.DATA_LIMIT, where, ConfigError)
    if data[:4] == b"PK\x03\x04":
        raise _err(path, key, f"{file} is a zip / .npz archive, not CSV text -- write the arrays as CSV columns")
    text = _files.decode(data, file, key, where, ConfigError)
    rows: List[List[float]] = []
    for lineno, rec in enumerate(csv.reader(io.StringIO(text, newline="")), start=1):
        if not rec or rec[0].lstrip().startswith("#"):
            continue
        vals = []
        for col, x in enumerate(rec, start=1):
            if x.strip() == "":
                vals.append(math.nan)
                continue
            try:
                vals.append(float(x))
            except ValueError:
                vals = None  # type: ignore[assignment]
                break
        if vals is None:
            if not rows:  # a header line
                continue
            raise _err(path, key, f"{file}:{lineno}:{col}: not a number (column {col} of line {lineno}) -- "
                                  "give numbers only below the header line")
        if len(vals) < ncols:
            raise _err(path, key, f"{file}:{lineno}: expected {ncols} columns, found {len(vals)}")
        vals = vals[: ncols + optional]
        rows.append(vals + [math.nan] * (ncols + optional - len(vals)))
    if not rows:
        raise _err(path, key, f"{file} holds no data rows")
    return np.asarray(rows, dtype=float)


def _series(path: Path, place: str, spec: Dict[str, Any]) -> None:
    kind = spec.get("type")
    if kind is None:
        raise _err(path, f"{place}.type", f"is missing -- add type = \"flux\" (or one of {', '.join(_CONDITION_TYPES)})")
    if not isinstance(kind, str) or kind.lower() not in _CONDITION_TYPES:
        raise _err(path, f"{place}.type", f"unknown condition {kind!r} -- use one of {', '.join(_CONDITION_TYPES)}")
    kind = spec["type"] = kind.lower()
    if kind == "nonreflecting":
        extra = [k for k in spec if k != "type"]
        if extra:
            raise _err(path, f"{place}.{extra[0]}", "a non-reflecting condition takes no data -- remove the key")
        return
    is_outlet = place.split(".")[0] in ("outlet", "outlets")
    if kind == "reflection":
        if not is_outlet:
            raise _err(path, f"{place}.type", "a reflection is an outlet condition")
        extra = [k for k in spec if k not in ("type", "rt")]
        if extra:
            raise _err(path, f"{place}.{extra[0]}", "a reflection outlet takes only rt -- remove the key")
        if "rt" not in spec:
            raise _err(path, f"{place}.rt", "is missing -- a reflection outlet needs rt (in [-1, 1])")
        rt = _number(path, f"{place}.rt", spec["rt"])
        if not -1.0 <= rt <= 1.0:
            raise _err(path, f"{place}.rt", f"must lie in [-1, 1]; got {rt}")
        return
    if "rt" in spec:
        raise _err(path, f"{place}.rt", f"belongs to a reflection outlet, not to a {kind} condition -- remove it")
    if kind == "windkessel":
        if not is_outlet:
            raise _err(path, f"{place}.type", "a Windkessel is an outlet condition")
        for k in ("r1", "c", "r2"):
            if k not in spec:
                raise _err(path, f"{place}.{k}", f"is missing -- a Windkessel needs r1, c and r2")
            x = _number(path, f"{place}.{k}", spec[k])
            if k == "r1" and x < 0:  # r1 = 0 is a plain RC outlet, as tg1d.Windkessel accepts
                raise _err(path, f"{place}.{k}", f"must be >= 0; got {x!r}")
            if k != "r1" and not x > 0:
                raise _err(path, f"{place}.{k}", f"must be > 0; got {x!r}")
        if "p_out" in spec:
            _number(path, f"{place}.p_out", spec["p_out"])
        return
    for k in ("r1", "c", "r2", "p_out"):
        if k in spec:
            raise _err(path, f"{place}.{k}", f"belongs to a Windkessel outlet, not to a {kind} condition -- remove it")
    if "columns" in spec:
        raise _err(path, f"{place}.columns", "is not supported: the samples are the file's first two columns (t, value) "
                                             "-- remove the key and put t and the value first")
    has_file = "file" in spec
    has_inline = "t" in spec or "values" in spec
    if has_file == has_inline:
        raise _err(path, f"{place}.file",
                   "give either file = \"samples.csv\" (columns t, value) or t = [...] and values = [...]")
    if has_file:
        if not isinstance(spec["file"], str):
            raise _err(path, f"{place}.file", "must be a string (a path relative to the config file)")
        data = _read_columns(path, f"{place}.file", path.parent / spec["file"], 2)
        spec["_t"], spec["_values"] = data[:, 0], data[:, 1]
    else:
        for k in ("t", "values"):
            if k not in spec:
                raise _err(path, f"{place}.{k}", "is missing -- give both t = [...] and values = [...]")
            if not isinstance(spec[k], list):
                raise _err(path, f"{place}.{k}", "must be a list of numbers")
            for i, x in enumerate(spec[k]):
                _number(path, f"{place}.{k}[{i}]", x)
        spec["_t"], spec["_values"] = np.asarray(spec["t"], float), np.asarray(spec["values"], float)
    if "periodic" in spec and not isinstance(spec["periodic"], bool):
        raise _err(path, f"{place}.periodic", "must be true or false")


def _observations(path: Path, o: Dict[str, Any], place: str = "observations") -> None:
    if "file" not in o:
        raise _err(path, f"{place}.file", "is missing -- give a CSV file with columns t, z, area, flux[, pressure]")
    if not isinstance(o["file"], str):
        raise _err(path, f"{place}.file", "must be a string (a path relative to the config file)")
    data = _read_columns(path, f"{place}.file", path.parent / o["file"], 4, optional=1)
    t, z = data[:, 0], data[:, 1]
    ts, zs = np.unique(t), np.unique(z)
    area = np.full((ts.size, zs.size), np.nan)
    flux = np.full((ts.size, zs.size), np.nan)
    it, iz = np.searchsorted(ts, t), np.searchsorted(zs, z)
    seen = np.zeros(area.shape, dtype=bool)
    for r, (k, j) in enumerate(zip(it, iz)):
        if seen[k, j]:
            raise _err(path, f"{place}.file", f"row {r + 1}: (t = {t[r]}, z = {z[r]}) appears twice -- one row per pair")
        seen[k, j] = True
    area[it, iz] = data[:, 2]
    flux[it, iz] = data[:, 3]
    pressure = None
    if np.any(np.isfinite(data[:, 4])):  # the optional fifth column
        pressure = np.full(area.shape, np.nan)
        pressure[it, iz] = data[:, 4]
    elif "weight_pressure" in o:
        raise _err(path, f"{place}.weight_pressure", "is given but the file has no pressure column (the fifth) -- "
                   "add it or remove the key")
    o["_t"], o["_z"], o["_area"], o["_flux"], o["_pressure"] = ts, zs, area, flux, pressure
    for k in ("weight_area", "weight_flux", "weight_pressure"):
        if k in o:
            w = _number(path, f"{place}.{k}", o[k])
            if w < 0:
                raise _err(path, f"{place}.{k}", f"must be >= 0; got {w}")


def _check_single_param(path: Path, key: str, name: str) -> None:
    if name not in _tg1d.PARAM_NAMES:
        close = difflib.get_close_matches(name, _tg1d.PARAM_NAMES, n=1)
        hint = f" -- did you mean `{close[0]}`?" if close else ""
        raise _err(path, key, f"unknown parameter{hint} (known: {', '.join(_tg1d.PARAM_NAMES)})")


def _estimate(path: Path, e: Dict[str, Any], check_name=_check_single_param, example: str = "beta = [1e4, 2e6]") -> None:
    params = e.get("params")
    if params is None:
        raise _err(path, "estimate.params", f"is missing -- add [estimate.params] with e.g. {example}")
    if not isinstance(params, dict) or not params:
        raise _err(path, "estimate.params", f"must be a table name = [lo, hi], e.g. {example}")
    for name, b in params.items():
        key = f"estimate.params.{name}"
        check_name(path, key, name)
        if not isinstance(b, list) or len(b) != 2:
            raise _err(path, key, "must be [lo, hi]")
        for i, x in enumerate(b):
            if isinstance(x, str):
                w = x.lower()
                if w == "none" or (i == 0 and w == "-inf") or (i == 1 and w in ("inf", "+inf")):
                    continue
                side = "lower" if i == 0 else "upper"
                raise _err(path, f"{key}[{i}]", f"{x!r} is no {side} bound -- give a number, \"none\" or "
                                                f"\"{'-inf' if i == 0 else 'inf'}\" (no {side} bound)")
            _number_or_list(path, f"{key}[{i}]", x)
    if "x0" in e:
        if not isinstance(e["x0"], dict):
            raise _err(path, "estimate.x0", "must be a table name = start")
        for name, v in e["x0"].items():
            if name not in params:
                raise _err(path, f"estimate.x0.{name}", f"is not estimated -- estimated: {', '.join(params)}")
            _number_or_list(path, f"estimate.x0.{name}", v)
    for k in ("max_iter", "maxcor", "maxls"):
        if k in e:
            _number(path, f"estimate.{k}", e[k], positive=True, integer=True)
    for k in ("gtol", "ftol"):  # >= 0, as tg1d.estimate (0 = that test off)
        if k in e:
            if _number(path, f"estimate.{k}", e[k]) < 0:
                raise _err(path, f"estimate.{k}", f"must be >= 0; got {e[k]!r}")
    if "global_search" in e:
        g = e["global_search"]
        if not (isinstance(g, str) and g.lower() in ("auto", "off")) and not (isinstance(g, int) and not isinstance(g, bool) and g >= 2):
            raise _err(path, "estimate.global_search", f"must be \"auto\", \"off\" or a number of points >= 2; got {g!r}")
    if "regularization" in e:
        r = e["regularization"]
        ok = (isinstance(r, str) and r.lower() in ("auto", "none")) or (
            isinstance(r, list) and len(r) == 2 and isinstance(r[0], str)
            and r[0].lower() in ("smooth", "identity") and isinstance(r[1], (int, float)) and r[1] >= 0)
        if not ok:
            raise _err(path, "estimate.regularization",
                       f"must be \"auto\", \"none\", [\"smooth\", gamma] or [\"identity\", gamma]; got {r!r}")


def _vessel(path: Path, place: str, v: Dict[str, Any]) -> Dict[str, Any]:
    """A [vessel] table checked (``place`` its key in the file)."""
    if "area0" not in v:
        raise _err(path, f"{place}.area0", "is missing -- give the rest area (cm^2): a number or one value per node")
    if ("beta" in v) == ("beta0" in v):
        raise _err(path, f"{place}.beta", "give exactly one of beta = ... (the paper's eq. 6) and beta0 = ...")
    if "nodes" in v:
        if not isinstance(v["nodes"], list):
            raise _err(path, f"{place}.nodes", "must be a list of node coordinates")
    elif "length" not in v or "n_elements" not in v:
        missing = "length" if "length" not in v else "n_elements"
        raise _err(path, f"{place}.{missing}", "is missing -- give start, length and n_elements, or nodes = [...]")
    for k, x in v.items():
        if k in ("area0", "beta0", "nodes"):
            _number_or_list(path, f"{place}.{k}", x)
        elif k == "n_elements":
            _number(path, f"{place}.n_elements", x, positive=True, integer=True)
            v[k] = int(x)
        else:
            _number(path, f"{place}.{k}", x)
    return v


def _time(path: Path, tm: Dict[str, Any]) -> Dict[str, Any]:
    for k in ("dt", "n_steps"):
        if k not in tm:
            raise _err(path, f"time.{k}", f"is missing -- add {k} = {'1e-5' if k == 'dt' else '990'} under [time]")
    _number(path, "time.dt", tm["dt"], positive=True)
    tm["n_steps"] = _number(path, "time.n_steps", tm["n_steps"], positive=True, integer=True)
    if "memory_budget" in tm:
        tm["memory_budget"] = _number(path, "time.memory_budget", tm["memory_budget"], positive=True, integer=True)
    return tm


def _output(path: Path, out: Dict[str, Any]) -> Dict[str, Any]:
    if "dir" in out:
        if not isinstance(out["dir"], str):
            raise _err(path, "output.dir", "must be a string")
        out_dir(path, out)  # relative, inside the current directory
    for k in ("figures", "save_simulation"):
        if k in out and not isinstance(out[k], bool):
            raise _err(path, f"output.{k}", "must be true or false")
    if "simulate_every" in out:
        out["simulate_every"] = _number(path, "output.simulate_every", out["simulate_every"], positive=True, integer=True)
    return out


def parse(doc: Dict[str, Any], path: Union[str, Path] = "<config>") -> Union[Config, "NetConfig"]:
    """Validate a parsed TOML document: a single vessel ([vessel], [inlet], [outlet]) or a
    network ([vessels.<name>], [[junctions]], [inlets.<name>], [outlets.<name>]; see
    :mod:`tg1d.netconfig`)."""
    path = Path(path)
    if "vessels" in doc or "junctions" in doc or "inlets" in doc or "outlets" in doc:
        from .netconfig import parse_network

        return parse_network(doc, path)
    for s in doc:
        if s not in _SECTIONS:
            close = difflib.get_close_matches(s, list(_SECTIONS), n=1)
            hint = f" -- did you mean [{close[0]}]?" if close else ""
            raise _err(path, s, f"unknown section{hint} (known sections: {', '.join(_SECTIONS)})")
    for s in _REQUIRED_SECTIONS:
        if s not in doc:
            raise _err(path, s, f"section [{s}] is missing -- see tg1d/examples/spec7.toml")
    for s, table in doc.items():
        _check_keys(path, s, table)
    v = _vessel(path, "vessel", dict(doc["vessel"]))
    inlet, outlet = dict(doc["inlet"]), dict(doc["outlet"])
    _series(path, "inlet", inlet)
    _series(path, "outlet", outlet)
    tm = _time(path, dict(doc["time"]))
    obs = None
    if "observations" in doc:
        obs = dict(doc["observations"])
        _observations(path, obs)
    est = None
    if "estimate" in doc:
        if obs is None:
            raise _err(path, "estimate", "needs observations -- add an [observations] section with a data file")
        est = dict(doc["estimate"])
        _estimate(path, est)
    out = _output(path, dict(doc.get("output", {})))
    return Config(path=path, vessel=v, inlet=inlet, outlet=outlet, time=tm, observations=obs, estimate=est, output=out)


def load(path: Union[str, Path]) -> Union[Config, "NetConfig"]:
    """Read and validate a TOML configuration file."""
    path = Path(path)
    if tomllib is None:  # pragma: no cover
        raise ConfigError("reading TOML needs Python >= 3.11 or the tomli package: pip install tomli")
    text = _files.read_text(path, "config", _files.CONFIG_LIMIT, error=ConfigError)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"invalid input `config`: {path} is not valid TOML: {e}") from None
    except RecursionError:
        raise ConfigError(f"invalid input `config`: {path} nests arrays or tables too deep to read") from None
    try:
        return parse(doc, path)
    except RecursionError:
        raise ConfigError(f"invalid input `config`: {path} nests values too deep") from None
