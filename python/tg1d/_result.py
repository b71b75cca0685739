"""Estimation from Python: :func:`estimate`, its result :class:`EstimateResult` (shaped like
scipy's ``OptimizeResult``), and saving / loading results as JSON + NPZ."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _tg1d
from ._tg1d import InputError, Problem

__all__ = ["EstimateResult", "estimate", "estimate_batch", "load_result", "DEFAULT"]

#: keyword-only options of :func:`estimate`
OPTIONS = ("gtol", "ftol", "maxcor", "maxls", "global_search", "regularization", "memory_budget",
           "restart_every", "log_scale", "method", "periodic", "periodic_rtol")

_FORMAT = "tg1d-estimate-result"
_FORMAT_VERSION = 1


class EstimateResult(dict):
    """The outcome of :func:`estimate`: a dict with attribute access, like scipy's
    ``OptimizeResult``.

    Fields
    ------
    x : ndarray
        the estimate, every parameter concatenated (in the order of ``params``)
    fun : float
        objective at the estimate (misfit J plus the regularization term, if any)
    jac : ndarray
        gradient of the objective at ``x``
    params : dict
        name -> ndarray (shape ``()`` for scalars such as ``"beta"``, ``(N+1,)`` for fields)
    nit, nfev, njev : int
        iterations, forward runs (every one: the start, the global scan, the trials),
        gradient evaluations
    success : bool
        converged (projected-gradient or relative-reduction test)
    status : int
        0 converged, 1 iteration limit, 2 line search failed or other, 3 stopped by the callback
    termination : str
        the test that stopped the run: "gtol", "ftol", "max_iter", "line_search_failed",
        "stopped" (or "other")
    message : str
        why it stopped (derived from ``termination``)
    trace : dict of arrays
        per iteration, what the solver computed: ``nit``, ``fun``, ``pg_norm`` (projected),
        ``step``, ``step_norm``, ``n_active``, ``ls_trials``, ``ls_evals``, ``nfev``
    J, J_rel, explained : float
        the misfit at the estimate (SPEC section 5), ``explained = 1 - sqrt(J_rel)``
    history : ndarray
        objective at the start and after each iteration
    problem : Problem
        the problem carrying the estimated values
    active : ndarray of int8
        -1 at a lower bound, +1 at an upper bound, 0 free (per component of ``x``)
    x_start : ndarray
        the start of the local search (after the global scan)
    n_scan : int
        forward runs of the global scan's grid (part of ``nfev``; the start's run is counted
        once, in ``nfev``)
    names, sizes : list
        parameter names and their lengths in ``x``
    """

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError as e:
            raise AttributeError(name) from e

    __setattr__ = dict.__setitem__  # type: ignore[assignment]
    __delattr__ = dict.__delitem__  # type: ignore[assignment]

    def __dir__(self):  # pragma: no cover - interactive nicety
        return list(self.keys())

    def __repr__(self) -> str:
        if not self:
            return type(self).__name__ + "()"
        order = [k for k in _REPR_ORDER if k in self] + sorted(k for k in self if k not in _REPR_ORDER)
        width = max(map(len, order)) + 1
        lines = []
        for k in order:
            v = self[k]
            if k == "params":
                text = "{" + ", ".join(f"{n!r}: {_short(a)}" for n, a in v.items()) + "}"
            else:
                text = _short(v)
            lines.append(k.rjust(width) + ": " + text)
        return "\n".join(lines)

    # -- persistence -----------------------------------------------------------------------

    def save(self, path: Union[str, Path]) -> Tuple[Path, Path]:
        """Write the result as ``<path>.json`` (scalars, names, the problem) and ``<path>.npz``
        (arrays). ``path`` may end in ``.json`` or ``.npz``. Returns both paths."""
        json_path, npz_path = _paths(path)
        arrays: Dict[str, Any] = {}
        fields: Dict[str, Any] = {}
        for k, v in self.items():
            if k == "problem":
                fields["problem"] = json.loads(v.to_json()) if v is not None else None
            elif k == "params":
                fields["params"] = list(v)
                for name, a in v.items():
                    arrays["params." + name] = np.asarray(a)
            elif k == "trace" and isinstance(v, dict):
                fields["trace"] = {"arrays": list(v)}
                for name, a in v.items():
                    arrays["trace." + name] = np.asarray(a)
            elif isinstance(v, np.ndarray):
                arrays[k] = v
            elif isinstance(v, (bool, int, float, str, list, tuple, type(None))):
                fields[k] = _json_safe(v)
            elif isinstance(v, (np.integer, np.floating, np.bool_)):
                fields[k] = _json_safe(v.item())
            # anything else (a user's addition) is not saved
        json_path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(npz_path, **arrays)
        doc = {"format": _FORMAT, "version": _FORMAT_VERSION, "tg1d": _tg1d.__version__, "fields": fields}
        json_path.write_text(json.dumps(doc, indent=1, allow_nan=False))
        return json_path, npz_path


_REPR_ORDER = (
    "message", "success", "status", "termination", "fun", "x", "params", "nit", "nfev", "njev", "jac",
    "J", "J_rel", "explained", "active", "x_start", "n_scan", "history", "problem",
)


def _short(v: Any) -> str:
    if isinstance(v, np.ndarray):
        with np.printoptions(precision=6, threshold=8, edgeitems=3):
            return np.array2string(v, separator=", ")
    return repr(v)


def _json_safe(v: Any) -> Any:
    """NaN and infinities as strings (strict JSON has none)."""
    if isinstance(v, float) and not math.isfinite(v):
        return {"float": repr(v)}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    return v


def _json_restore(v: Any) -> Any:
    if isinstance(v, dict) and set(v) == {"float"}:
        return float(v["float"])
    if isinstance(v, list):
        return [_json_restore(x) for x in v]
    return v


def _paths(path: Union[str, Path]) -> Tuple[Path, Path]:
    import os

    text = os.fspath(path)
    if not isinstance(text, str):
        raise InputError(f"invalid input `path`: must be a str or a path; got a {type(path).__name__}")
    if text == "" or text.endswith(("/", os.sep)) or Path(text).is_dir():
        # Path("dir/") is Path("dir"): the files would land beside the directory as dir.json
        raise InputError(
            f"invalid input `path`: {text!r} is a directory -- give a file name in it "
            f"(e.g. {os.path.join(text or '.', 'result')!r}; .json and .npz are added)"
        )
    p = Path(text)
    if p.suffix in (".json", ".npz"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".json"), p.with_name(p.name + ".npz")


def load_result(path: Union[str, Path]) -> EstimateResult:
    """Read a result written by :meth:`EstimateResult.save` (``path`` with or without the
    ``.json`` / ``.npz`` suffix). A missing, damaged or foreign file is an :class:`InputError`
    naming ``path`` and what is wrong."""
    json_path, npz_path = _paths(path)

    def bad(what: str) -> InputError:
        return InputError(f"invalid input `path`: {what} -- give the path passed to EstimateResult.save()")

    if not json_path.exists():
        raise bad(f"{json_path} does not exist")
    if not npz_path.exists():
        raise bad(f"{npz_path} (the arrays of the result) does not exist")
    try:
        doc = json.loads(json_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise bad(f"{json_path} is not valid JSON ({e}); the file is damaged") from None
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
        raise bad(f"{json_path} is not a tg1d estimate result")
    fields = doc.get("fields")
    if not isinstance(fields, dict):
        raise bad(f"{json_path} has no `fields` object; the file is damaged")
    try:
        with np.load(npz_path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # zipfile.BadZipFile, ValueError, OSError, EOFError ...
        raise bad(f"{npz_path} cannot be read as NPZ ({type(e).__name__}: {e}); the file is damaged") from None
    res = EstimateResult()
    for k, v in fields.items():
        if k == "problem":
            try:
                res["problem"] = Problem.from_json(json.dumps(v)) if v is not None else None
            except ValueError as e:
                raise bad(f"{json_path}: the saved problem does not read back ({e})") from None
        elif k == "trace" and isinstance(v, dict) and isinstance(v.get("arrays"), list):
            missing = [name for name in v["arrays"] if "trace." + str(name) not in arrays]
            if missing:
                raise bad(f"{npz_path} lacks the trace column {missing[0]!r}; the two files do not belong together")
            res["trace"] = {name: arrays.pop("trace." + name) for name in v["arrays"]}
        elif k == "params":
            if not isinstance(v, list):
                raise bad(f"{json_path}: `params` must be a list of names; the file is damaged")
            missing = [name for name in v if "params." + str(name) not in arrays]
            if missing:
                raise bad(f"{npz_path} lacks the values of parameter {missing[0]!r}; the two files do not belong together")
            res["params"] = {name: arrays.pop("params." + name) for name in v}
        else:
            res[k] = _json_restore(v)
    res.update(arrays)
    return res


# -- estimate --------------------------------------------------------------------------------


class _Default:
    """The value of an option not given: the core's default applies (see :func:`estimate`)."""

    _instance = None

    def __new__(cls):
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "<default>"

    def __reduce__(self):
        return (_Default, ())


#: an option not given (the core decides its value)
DEFAULT: Any = _Default()


def _given(**options: Any) -> Dict[str, Any]:
    """The options given (the others keep the core's defaults)."""
    return {k: v for k, v in options.items() if v is not DEFAULT}


def estimate(
    problem: Problem,
    obs: Union["_tg1d.Observations", "_tg1d.CuffPressure", "_tg1d.MeanFlow", "_tg1d.FlowSplit", Sequence[Any]],
    params: Mapping[str, Any],
    x0: Optional[Union[Mapping[str, Any], np.ndarray]] = None,
    max_iter: int = 100,
    callback: Optional[Callable[[EstimateResult], Any]] = None,
    *,
    gtol: Optional[float] = DEFAULT,
    ftol: Optional[float] = DEFAULT,
    maxcor: Optional[int] = DEFAULT,
    maxls: Optional[int] = DEFAULT,
    global_search: Any = DEFAULT,
    regularization: Any = DEFAULT,
    memory_budget: Optional[int] = DEFAULT,
    restart_every: Optional[int] = DEFAULT,
    log_scale: Optional[bool] = DEFAULT,
    method: Optional[str] = DEFAULT,
    periodic: Optional[bool] = DEFAULT,
    periodic_rtol: Optional[float] = DEFAULT,
    progress: bool = False,
    scan_progress: Optional[bool] = None,
    **unknown: Any,
) -> EstimateResult:
    """Estimate parameters of ``problem`` from ``obs`` by a bounded (projected) L-BFGS on the
    exact adjoint gradient.

    Parameters
    ----------
    problem : Problem
        the model, one vessel or a network; its current values are the start unless ``x0``
        says otherwise
    obs : Observations, clinical data, or a list of them
        the measurements: waveforms (:class:`Observations`) and clinical data
        (:class:`CuffPressure`, :class:`MeanFlow`, :class:`FlowSplit`; docs/model.md §5.1), e.g.
        ``[flow_waveform, tg1d.CuffPressure(z=1.0, t_window=(2.0, 3.0), systolic=...,
        diastolic=...)]``; on a network each item names its vessel (``vessel=``) and ``J`` is
        the sum over them; a single vessel takes at most one :class:`Observations`
    params : dict name -> (lo, hi)
        the parameters to estimate and their bounds; ``lo``/``hi`` are floats or, for the fields
        ``"area0"`` / ``"beta0"``, arrays of shape ``(N+1,)``; ``None`` for no bound. Required:
        e.g. ``{"beta": (1e4, 2e6)}``; on a network ``"<vessel>.<name>"``, e.g.
        ``{"iliac_L.r2": (1e3, 1e5)}``. A network estimation is the local search from the start
        (no global scan, no field regularization).
    x0 : dict name -> start, or a flat array
        missing names start at the problem's values
    max_iter : int
        iteration limit of the local search
    callback : callable(intermediate_result)
        called after each iteration with an :class:`EstimateResult` holding what the solver
        computed: ``x``, ``params``, ``fun``, ``nit``, ``nfev``, ``pg_norm`` (inf-norm of the
        projected gradient of the scaled problem, the quantity compared with ``gtol``; 0 for a
        component held at a bound), ``step`` (line-search step), ``step_norm``, ``n_active``
        (components at a bound), ``ls_trials``, ``ls_evals``; raise ``StopIteration`` to stop
        (status 3)

    Keyword-only options (not given: the default; the rules live in the core)
    --------------------------------------------------------------------------
    gtol : float, default 1e-8
        stop when the inf-norm of the projected gradient of ``J / J_start`` over the parameters
        mapped onto the unit box is ``<= gtol`` (``J_start``: the objective where the local
        search starts). The tests are relative: scaling every weight, or the parameters and
        their bounds, changes nothing. None: the default.
    ftol : float, default 1e-10
        stop when ``(J_k - J_{k+1}) / max(J_k, J_{k+1}, J_start) <= ftol``. None: the default.
    maxcor : int, default 10
        L-BFGS memory. None: the default.
    maxls : int, default 20
        line-search trials per iteration. None: the default.
    global_search : "auto" (default), "off", None (= "off") or points per component
        a coarse scan against cycle skipping when at most 2 components have finite bounds
        (at most 10 000 forward runs); the scan's forward runs use every core
        (``RAYON_NUM_THREADS`` limits them), the result is the same
    regularization : "auto" (default), None (= "none"), ("smooth", gamma), ("identity", gamma)
        the Tikhonov term on field parameters; "auto": smoothness with an automatic weight
    memory_budget : int or None, default the problem's
        bytes the adjoint may keep; None: full history when it fits in 2 GiB, binomial
        checkpointing inside 2 GiB otherwise
    restart_every : int, default 0 (networks only)
        every this many iterations, start every later run from the end state of the current
        iterate's run, re-evaluate there and go on with the L-BFGS memory kept: a periodic
        restart for data of the periodic state (runs of whole cycles, the misfit best on the last
        of two or more; docs/model.md §9, "Estimation from the periodic state"). The result's
        ``restarts`` counts them, and its ``problem`` starts from the state its last runs used
    log_scale : bool, default False (networks only)
        scale every parameter component with bounds ``0 < lo < hi < inf`` in its logarithm
        rather than linearly between its bounds (the solver's steps and stopping tests are then
        in ``ln(theta / lo) / ln(hi / lo)``): resistances or stiffnesses bounded over decades
    method : "lbfgs" (default) or "gauss_newton" (networks only)
        the local search: the projected L-BFGS on the adjoint gradient (one forward and one
        backward sweep per gradient, whatever the number of parameters), or damped Gauss–Newton
        (Levenberg–Marquardt) with the Jacobian of the residuals from one tangent-linear run per
        parameter component (docs/model.md §6, "Gauss–Newton"): each iteration costs about as
        many gradients as there are components, and on least-squares fits with small residuals
        and a wide spread of curvatures (noise-free twins) it needs far fewer iterations. It
        uses ``max_iter``, ``gtol``, ``ftol``, ``maxls`` (trials per iteration) and
        ``log_scale``; ``njev`` counts its tangent runs and its adjoint gradients (one per
        accepted point); ``restart_every`` is refused; with ``periodic`` its Jacobian's columns go
        through the periodic state too (a tangent fixed point per column)
    periodic : bool, default False (networks)
        data of the periodic state: the problem is one cycle (``n_steps = T / dt``) and every
        run is that cycle from the periodic state of its own parameters (the Anderson-accelerated
        driver of ``Problem.periodic``, each search from the state found last), its gradient
        through that state (implicit function theorem: adjoint sweeps of the cycle to the fixed
        point of the start state's adjoint; docs/model.md §9, "Estimation on the periodic
        state"). Exact where the one-cycle gradient of a restart is not, at the price of a few
        cycles per run and a few gradients per gradient: the result's ``periodic_cycles`` and
        ``periodic_sweeps`` count them. ``restart_every`` is refused with it
    periodic_rtol : float, default 1e-8
        with ``periodic``: the relative tolerance of each periodic state (the start state's
        change over a cycle) and of the adjoint's fixed point
    progress : bool, default False
        print one line per iteration on ``sys.stderr`` (iteration, objective, projected-gradient
        norm, forward runs so far), and one when the global scan ends (its points, how many
        failed, its time, the best and the start J); the callback, if any, is still called
    scan_progress : bool, default ``progress``
        the line of the global scan alone (e.g. with a callback of one's own for the iterations)

    Returns
    -------
    EstimateResult
        ``termination`` names the test that stopped the run (``"gtol"``, ``"ftol"``,
        ``"max_iter"``, ``"line_search_failed"``, ``"stopped"``), ``status`` its scipy-like
        code, ``message`` its text; ``trace`` holds the callback's values of every iteration.
    """
    _reject_unknown(unknown, "estimate", OPTIONS)
    if not isinstance(problem, Problem):
        raise InputError(f"invalid input `problem`: must be a tg1d.Problem; got a {type(problem).__name__}")
    if not isinstance(progress, (bool, np.bool_)):
        raise _tg1d.InputTypeError(
            f"invalid input `progress`: must be True or False; got a {type(progress).__name__}")
    if callback is not None and not callable(callback):
        raise InputError(f"invalid input `callback`: must be callable; got a {type(callback).__name__}")
    cb = None
    if callback is not None or progress:

        def cb(info: dict) -> None:
            if progress:
                _progress_line(info)
            if callback is not None:
                callback(EstimateResult(info))

    options = _given(gtol=gtol, ftol=ftol, maxcor=maxcor, maxls=maxls, global_search=global_search,
                     regularization=regularization, memory_budget=memory_budget,
                     restart_every=restart_every, log_scale=log_scale, method=method,
                     periodic=periodic, periodic_rtol=periodic_rtol)
    if scan_progress is None:
        scan_progress = bool(progress)
    elif not isinstance(scan_progress, (bool, np.bool_)):
        raise _tg1d.InputTypeError(
            f"invalid input `scan_progress`: must be True, False or None; got a {type(scan_progress).__name__}")
    raw = _tg1d.estimate(problem, obs, _plain(params), x0=_plain(x0), max_iter=max_iter, callback=cb,
                         scan_progress=bool(scan_progress), **options)
    return EstimateResult(raw)


def _progress_line(info: Mapping[str, Any]) -> None:
    """One line of ``estimate(progress=True)`` on stderr."""
    import sys

    sys.stderr.write(
        "estimate: iteration {nit}, J = {fun:.6e}, |projected gradient| = {pg:.3e}, forward runs {nfev}\n".format(
            nit=info.get("nit"), fun=float(info.get("fun", float("nan"))),
            pg=float(info.get("pg_norm", float("nan"))), nfev=info.get("nfev")))
    sys.stderr.flush()


def _reject_unknown(unknown: Mapping[str, Any], function: str, known: Sequence[str]) -> None:
    """A misspelt option is an InputError naming it (and the closest known one)."""
    if unknown:
        import difflib

        name = sorted(unknown)[0]
        close = difflib.get_close_matches(name, list(known), n=1)
        hint = f" -- did you mean `{close[0]}`?" if close else ""
        raise InputError(
            f"invalid input `{name}`: unknown option of {function}{hint} -- known options: {', '.join(known)}"
        )


def _plain(v: Any) -> Any:
    """A mapping as a dict (the core takes dicts); anything else as it is (the core checks)."""
    return dict(v) if isinstance(v, Mapping) else v


def estimate_batch(
    items: Sequence[Any],
    threads: Optional[int] = None,
    return_errors: bool = False,
    *,
    progress: bool = False,
    max_iter: Optional[int] = DEFAULT,
    gtol: Optional[float] = DEFAULT,
    ftol: Optional[float] = DEFAULT,
    maxcor: Optional[int] = DEFAULT,
    maxls: Optional[int] = DEFAULT,
    global_search: Any = DEFAULT,
    regularization: Any = DEFAULT,
    memory_budget: Optional[int] = DEFAULT,
    restart_every: Optional[int] = DEFAULT,
    log_scale: Optional[bool] = DEFAULT,
    method: Optional[str] = DEFAULT,
    periodic: Optional[bool] = DEFAULT,
    periodic_rtol: Optional[float] = DEFAULT,
    **unknown: Any,
) -> List[Any]:
    """Run many independent estimations in parallel on all cores (the GIL released).

    ``items`` is a sequence of ``(problem, obs, params)`` or ``(problem, obs, params, x0)``
    tuples (``obs``, ``params`` and ``x0`` as in :func:`estimate`); single-vessel and network
    problems may be mixed (on a network ``obs`` is a list of per-vessel Observations and the
    names are ``"<vessel>.<name>"``). ``threads=None`` uses all cores, ``1`` runs serially (at
    most 256). The results are in order, bitwise those of :func:`estimate` called item by item,
    whatever ``threads``. A failure raises its own class (e.g. :class:`CflError` with its
    ``vessel``, ``step``, ``node``), its message prefixed by ``items[k]``; with
    ``return_errors=True`` an item that fails gives its exception object in the list instead.
    ``progress=True`` prints a line on stderr as each item finishes (in the order they finish):
    its index, J and iterations (or its error), and its time.
    The options are those of :func:`estimate`, parsed by the same rules (``memory_budget`` not
    given: each item's problem's).

    >>> fits = tg1d.estimate_batch([(net_problem, [obs_aorta, obs_iliac], {"iliac_L.r2": (1e3, 1e5)}),
    ...                             (vessel_problem, obs, {"beta": (1e4, 2e6)})])   # doctest: +SKIP
    """
    _reject_unknown(unknown, "estimate_batch", ("max_iter",) + OPTIONS)
    packed = []
    for k, it in enumerate(items):
        it = tuple(it) if isinstance(it, (tuple, list)) else it
        if isinstance(it, tuple) and len(it) == 3:
            it = it + (None,)
        if not isinstance(it, tuple) or len(it) != 4:
            raise InputError(f"invalid input `items[{k}]`: give (problem, obs, params) or (problem, obs, params, x0)")
        p, o, params, x0 = it
        packed.append((p, o, _plain(params), _plain(x0)))
    options = _given(max_iter=max_iter, gtol=gtol, ftol=ftol, maxcor=maxcor, maxls=maxls,
                     global_search=global_search, regularization=regularization, memory_budget=memory_budget,
                     restart_every=restart_every, log_scale=log_scale, method=method,
                     periodic=periodic, periodic_rtol=periodic_rtol)
    if not isinstance(progress, (bool, np.bool_)):
        raise _tg1d.InputTypeError(
            f"invalid input `progress`: must be True or False; got a {type(progress).__name__}")
    raw = _tg1d.estimate_batch(packed, threads=threads, return_errors=return_errors,
                               progress=bool(progress), **options)
    return [r if isinstance(r, BaseException) else EstimateResult(r) for r in raw]
