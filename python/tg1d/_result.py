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

__all__ = ["EstimateResult", "estimate", "load_result"]

#: keyword options of :func:`estimate` besides the named arguments
OPTIONS = ("gtol", "ftol", "maxcor", "maxls", "global_search", "regularization", "memory_budget")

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
        iterations, forward evaluations (the global scan included), gradient evaluations
    success : bool
        converged (projected-gradient or relative-reduction test)
    status : int
        0 converged, 1 iteration limit, 2 line search failed or other, 3 stopped by the callback
    message : str
        why it stopped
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
        forward runs of the global scan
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
    "message", "success", "status", "fun", "x", "params", "nit", "nfev", "njev", "jac",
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
    p = Path(path)
    if p.suffix in (".json", ".npz"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".json"), p.with_name(p.name + ".npz")


def load_result(path: Union[str, Path]) -> EstimateResult:
    """Read a result written by :meth:`EstimateResult.save` (``path`` with or without the
    ``.json`` / ``.npz`` suffix)."""
    json_path, npz_path = _paths(path)
    if not json_path.exists():
        raise InputError(f"invalid input `path`: {json_path} does not exist -- give the path passed to save()")
    doc = json.loads(json_path.read_text())
    if doc.get("format") != _FORMAT:
        raise InputError(f"invalid input `path`: {json_path} is not a tg1d estimate result")
    fields = doc["fields"]
    res = EstimateResult()
    with np.load(npz_path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in fields.items():
        if k == "problem":
            res["problem"] = Problem.from_json(json.dumps(v)) if v is not None else None
        elif k == "params":
            res["params"] = {name: arrays.pop("params." + name) for name in v}
        else:
            res[k] = _json_restore(v)
    res.update(arrays)
    return res


# -- estimate --------------------------------------------------------------------------------


def _split(problem: Problem, names, x: np.ndarray) -> Dict[str, np.ndarray]:
    out = {}
    off = 0
    for name in names:
        cur = problem.get_param(name)
        n = cur.size
        block = np.asarray(x[off:off + n], dtype=np.float64)
        out[name] = block.reshape(cur.shape)
        off += n
    return out


def estimate(
    problem: Problem,
    obs: "_tg1d.Observations",
    params: Optional[Mapping[str, Any]] = None,
    x0: Optional[Union[Mapping[str, Any], np.ndarray]] = None,
    max_iter: int = 100,
    callback: Optional[Callable[[EstimateResult], Any]] = None,
    **options: Any,
) -> EstimateResult:
    """Estimate parameters of ``problem`` from ``obs`` by a bounded (projected) L-BFGS on the
    exact adjoint gradient.

    Parameters
    ----------
    problem : Problem
        the model; its current values are the start unless ``x0`` says otherwise
    obs : Observations
        the measurements
    params : dict name -> (lo, hi)
        the parameters to estimate and their bounds; ``lo``/``hi`` are floats or, for the fields
        ``"area0"`` / ``"beta0"``, arrays of shape ``(N+1,)``; ``None`` for no bound.
        Default ``{"beta": (1e4, 2e6)}``.
    x0 : dict name -> start, or a flat array
        missing names start at the problem's values
    max_iter : int
        iteration limit of the local search
    callback : callable(intermediate_result)
        called after each iteration with an :class:`EstimateResult` holding ``x``, ``fun``,
        ``params``, ``nit``, ``nfev``, ``pg_norm``; raise ``StopIteration`` to stop (status 3)
    **options
        ``gtol`` (inf-norm of the projected gradient in scaled variables, default 1e-8),
        ``ftol`` (relative reduction of J, default 1e-10), ``maxcor`` (L-BFGS memory, 10),
        ``maxls`` (line-search trials, 20), ``global_search`` (``"auto"``: a coarse scan against
        cycle skipping when at most 2 components have finite bounds; ``"off"``; or points per
        component; the scan's forward runs use every core, ``RAYON_NUM_THREADS`` limits them,
        the result is the same), ``regularization`` (``"auto"``: smoothness on field parameters with an
        automatic weight; ``None``; ``("smooth", gamma)``; ``("identity", gamma)``),
        ``memory_budget`` (bytes the adjoint may keep; default the problem's; None: full history when it fits in 2 GiB, binomial checkpointing inside 2 GiB otherwise)
    """
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise InputError(
            f"invalid input `{unknown[0]}`: unknown option of estimate -- known options: {', '.join(OPTIONS)}"
        )
    if not isinstance(problem, Problem):
        raise InputError(f"invalid input `problem`: must be a tg1d.Problem; got a {type(problem).__name__}")
    if params is None:
        params = {"beta": _tg1d.BETA_BOUNDS}
    if not isinstance(params, Mapping):
        raise InputError(
            "invalid input `params`: must be a dict name -> (lo, hi), e.g. {'beta': (1e4, 2e6)}; "
            f"got a {type(params).__name__}"
        )
    kw: Dict[str, Any] = {}
    for k in ("gtol", "ftol", "maxcor", "maxls"):
        if options.get(k) is not None:
            kw[k] = options[k]
    if "global_search" in options:
        gs = options["global_search"]
        kw["global_search"] = "off" if gs is None else gs
    if "regularization" in options:
        r = options["regularization"]
        kw["regularization"] = "none" if r is None else r
    kw["memory_budget"] = options.get("memory_budget", problem.memory_budget)

    names = list(params)
    cb = None
    if callback is not None:
        if not callable(callback):
            raise InputError(f"invalid input `callback`: must be callable; got a {type(callback).__name__}")

        def cb(info: dict) -> None:
            ir = EstimateResult(info)
            ir["params"] = _split(problem, names, info["x"])
            callback(ir)

    x0_arg: Any = dict(x0) if isinstance(x0, Mapping) else x0
    raw = _tg1d.estimate(problem, obs, dict(params), x0=x0_arg, max_iter=max_iter, callback=cb, **kw)
    return EstimateResult(raw)


def estimate_batch(
    items: Sequence[Any],
    threads: Optional[int] = None,
    return_errors: bool = False,
    **options: Any,
) -> List[Any]:
    """Run many independent estimations in parallel on all cores (the GIL released).

    ``items`` is a sequence of ``(problem, obs, params)`` or ``(problem, obs, params, x0)``
    tuples (``params`` as in :func:`estimate`); ``threads=None`` uses all cores, ``1`` runs
    serially. The results are bitwise those of serial runs, in order. With
    ``return_errors=True`` an item that fails gives its exception object in the list instead of
    raising. ``options``: ``max_iter``, ``gtol``, ``ftol``, ``global_search``,
    ``regularization``, ``memory_budget`` (see :func:`estimate`).
    """
    known = ("max_iter", "gtol", "ftol", "global_search", "regularization", "memory_budget")
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise InputError(
            f"invalid input `{unknown[0]}`: unknown option of estimate_batch -- known options: {', '.join(known)}"
        )
    packed = []
    for k, it in enumerate(items):
        it = tuple(it)
        if len(it) == 3:
            it = it + (None,)
        if len(it) != 4:
            raise InputError(f"invalid input `items[{k}]`: give (problem, obs, params) or (problem, obs, params, x0)")
        p, o, params, x0 = it
        packed.append((p, o, dict(params), dict(x0) if isinstance(x0, Mapping) else x0))
    kw = dict(options)
    if "global_search" in kw and kw["global_search"] is None:
        kw["global_search"] = "off"
    if "regularization" in kw and kw["regularization"] is None:
        kw["regularization"] = "none"
    raw = _tg1d.estimate_batch(packed, threads=threads, return_errors=return_errors, **kw)
    return [r if isinstance(r, BaseException) else EstimateResult(r) for r in raw]
