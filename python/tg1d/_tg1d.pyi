# Hand-written stubs of the extension module tg1d._tg1d (the Rust binding of tg1d-core).
# Checked with: python -m mypy.stubtest tg1d._tg1d (scripts/test-all.sh runs it)

from typing import (
    Any,
    Callable,
    Dict,
    List,
    Literal,
    Optional,
    Sequence,
    Tuple,
    Union,
    final,
    overload,
)

import numpy as np
import numpy.typing as npt

_F64 = npt.NDArray[np.float64]
_ArrayLike = npt.ArrayLike
_Condition = Union["Flux", "Pressure", "Area", "NonReflecting", "Windkessel"]

__all__ = [
    "Area",
    "BETA_BOUNDS",
    "BETA_PRIOR",
    "BETA_START",
    "BETA_TRUE",
    "CFL_LIMIT",
    "CflError",
    "CuffPressure",
    "DEFAULT_FRICTION",
    "DEFAULT_SHARPNESS",
    "DataError",
    "EstimationError",
    "FlowSplit",
    "Flux",
    "InputError",
    "InputTypeError",
    "Junction",
    "JunctionError",
    "MIN_PARALLEL_NODES",
    "MMHG",
    "MeanFlow",
    "Misfit",
    "NegativeAreaError",
    "Network",
    "NetworkSimulation",
    "NonFiniteError",
    "NonReflecting",
    "Observations",
    "NotPeriodicError",
    "PARAM_NAMES",
    "PeriodicResult",
    "Pressure",
    "Problem",
    "Reflection",
    "SAMPLINGS",
    "Simulation",
    "SupercriticalError",
    "Tg1dError",
    "Truth",
    "Vessel",
    "WallLawError",
    "Windkessel",
    "__version__",
    "_from_json",
    "cpu_level",
    "estimate",
    "estimate_batch",
    "identifiability",
    "load_openbf",
    "reference_truth",
    "release_snapshot_buffer",
    "set_threads",
    "study",
    "study_row",
    "threads",
]
__version__: str
PARAM_NAMES: Tuple[str, ...]
BETA_TRUE: float
BETA_START: float
BETA_PRIOR: float
BETA_BOUNDS: Tuple[float, float]
CFL_LIMIT: float
DEFAULT_FRICTION: float
SAMPLINGS: List[Tuple[int, int]]

# -- errors ------------------------------------------------------------------------------------

class Tg1dError(ValueError): ...
class InputError(Tg1dError): ...
class InputTypeError(InputError, TypeError): ...
class DataError(Tg1dError): ...
class NegativeAreaError(Tg1dError): ...
class NonFiniteError(Tg1dError): ...
class SupercriticalError(Tg1dError): ...
class CflError(Tg1dError): ...
class WallLawError(Tg1dError): ...
class EstimationError(Tg1dError): ...
class JunctionError(Tg1dError): ...
class NotPeriodicError(Tg1dError):
    """A run to the periodic state reached ``max_cycles`` above its tolerance (with
    ``require_converged=True`` or from ``PeriodicResult.check_converged()``); attributes
    ``cycles``, ``vessel`` (the one farthest from its tolerance), ``change``, ``tol``."""

# -- model -------------------------------------------------------------------------------------

@final
class Vessel:
    def __new__(
        cls,
        length: Optional[float] = None,
        n_elements: Optional[int] = None,
        start: Optional[float] = None,
        nodes: Optional[_ArrayLike] = None,
        area0: Optional[_ArrayLike] = None,
        beta: Optional[float] = None,
        beta0: Optional[_ArrayLike] = None,
        beta1: float = 0.5,
        alpha: float = 1.0,
        friction: float = ...,
        density: float = 1.0,
        external_pressure: float = 0.0,
        wall_viscosity: Optional[_ArrayLike] = None,
    ) -> Vessel: ...
    @property
    def z(self) -> _F64: ...
    @property
    def nodes(self) -> _F64: ...
    @property
    def h(self) -> _F64: ...
    @property
    def area0(self) -> _F64: ...
    @property
    def beta0(self) -> _F64: ...
    @property
    def wall_viscosity(self) -> Optional[_F64]: ...
    @property
    def beta(self) -> Optional[float]: ...
    @property
    def beta1(self) -> float: ...
    @property
    def alpha(self) -> float: ...
    @property
    def friction(self) -> float: ...
    @property
    def density(self) -> float: ...
    @property
    def external_pressure(self) -> float: ...
    @property
    def n_elements(self) -> int: ...
    @property
    def n_nodes(self) -> int: ...
    @property
    def length(self) -> float: ...
    @property
    def start(self) -> float: ...
    def pressure(self, area: _ArrayLike) -> _F64: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str) -> Vessel: ...
    def __reduce__(self) -> Tuple[Any, Tuple[str, str]]: ...

@final
class Flux:
    def __new__(cls, t: _ArrayLike, q: _ArrayLike, periodic: Optional[bool] = None) -> Flux: ...
    @property
    def t(self) -> _F64: ...
    @property
    def q(self) -> _F64: ...
    @property
    def values(self) -> _F64: ...
    @property
    def periodic(self) -> bool: ...
    def __reduce__(self) -> Tuple[Any, Tuple[_F64, _F64, bool]]: ...

@final
class Pressure:
    def __new__(cls, t: _ArrayLike, p: _ArrayLike, periodic: Optional[bool] = None) -> Pressure: ...
    @property
    def t(self) -> _F64: ...
    @property
    def p(self) -> _F64: ...
    @property
    def values(self) -> _F64: ...
    @property
    def periodic(self) -> bool: ...
    def __reduce__(self) -> Tuple[Any, Tuple[_F64, _F64, bool]]: ...

@final
class Area:
    def __new__(cls, t: _ArrayLike, a: _ArrayLike, periodic: Optional[bool] = None) -> Area: ...
    @property
    def t(self) -> _F64: ...
    @property
    def a(self) -> _F64: ...
    @property
    def values(self) -> _F64: ...
    @property
    def periodic(self) -> bool: ...
    def __reduce__(self) -> Tuple[Any, Tuple[_F64, _F64, bool]]: ...

@final
class NonReflecting:
    def __new__(cls) -> NonReflecting: ...
    def __reduce__(self) -> Tuple[Any, Tuple[()]]: ...

@final
class Windkessel:
    def __new__(cls, r1: float, c: float, r2: float, p_out: float = 0.0) -> Windkessel: ...
    @property
    def r1(self) -> float: ...
    @property
    def c(self) -> float: ...
    @property
    def r2(self) -> float: ...
    @property
    def p_out(self) -> float: ...
    def __reduce__(self) -> Tuple[Any, Tuple[float, float, float, float]]: ...

@final
class Observations:
    def __new__(
        cls,
        z: _ArrayLike,
        t: _ArrayLike,
        area: Optional[_ArrayLike] = None,
        flux: Optional[_ArrayLike] = None,
        weight_area: Optional[_ArrayLike] = None,
        weight_flux: Optional[_ArrayLike] = None,
        pressure: Optional[_ArrayLike] = None,
        weight_pressure: Optional[_ArrayLike] = None,
        vessel: Optional[str] = None,
    ) -> Observations: ...
    @property
    def vessel(self) -> Optional[str]: ...
    @property
    def z(self) -> _F64: ...
    @property
    def t(self) -> _F64: ...
    @property
    def area(self) -> _F64: ...
    @property
    def flux(self) -> _F64: ...
    @property
    def pressure(self) -> Optional[_F64]: ...
    @property
    def weight_area(self) -> _F64: ...
    @property
    def weight_flux(self) -> _F64: ...
    @property
    def weight_pressure(self) -> Optional[_F64]: ...
    @property
    def nz(self) -> int: ...
    @property
    def nt(self) -> int: ...
    @property
    def shape(self) -> Tuple[int, int]: ...
    @property
    def n_measured(self) -> int: ...
    def __reduce__(self) -> Tuple[Any, Tuple[Any, ...]]: ...

DEFAULT_SHARPNESS: float
"""The default sharpness of the soft maximum / minimum of :class:`CuffPressure`: 10/mmHg (cm²/dyn)."""
MMHG: float
MIN_PARALLEL_NODES: int
"""1 mmHg in dyn/cm² (1333.22)."""

@final
class CuffPressure:
    """Cuff systolic and diastolic pressure (dyn/cm²) at section ``z`` of a vessel over the
    window ``t_window = (t0, t1)`` (one cardiac cycle, say), NaN = not measured.

    The model values are the soft maximum and soft minimum of the site's pressure over the
    steps of the window, ``(1/k) log(mean_n exp(k P_n))`` with ``k = sharpness`` (``-k`` for
    the minimum), trapezoid weights in time. They sit inside the true extremes: with the
    default ``10/mmHg`` about 0.4 mmHg below the systolic and 0.7 mmHg above the diastolic
    pressure of a 50/16 mmHg pulse (docs/model.md §5.1). The gradient is exact.

    >>> import tg1d
    >>> c = tg1d.CuffPressure(z=1.0, t_window=(2.0, 3.0), systolic=120 * tg1d.MMHG,
    ...                       diastolic=80 * tg1d.MMHG, weight_systolic=1e-3, vessel="aorta")
    >>> c.vessel, c.t_window
    ('aorta', (2.0, 3.0))

    Give it with the other observations: ``problem.misfit([obs, c])``,
    ``tg1d.estimate(problem, [obs, c], {...})``.
    """

    def __new__(
        cls,
        z: float,
        t_window: Tuple[float, float],
        systolic: Optional[float] = None,
        diastolic: Optional[float] = None,
        weight_systolic: Optional[float] = None,
        weight_diastolic: Optional[float] = None,
        sharpness: Optional[float] = None,
        vessel: Optional[str] = None,
    ) -> CuffPressure: ...
    @property
    def z(self) -> float: ...
    @property
    def t_window(self) -> Tuple[float, float]: ...
    @property
    def systolic(self) -> float: ...
    @property
    def diastolic(self) -> float: ...
    @property
    def weight_systolic(self) -> float: ...
    @property
    def weight_diastolic(self) -> float: ...
    @property
    def sharpness(self) -> float: ...
    @property
    def vessel(self) -> Optional[str]: ...
    def __reduce__(self) -> Tuple[Any, Tuple[Any, ...]]: ...

@final
class MeanFlow:
    """Mean flow (cm³/s) at section ``z`` of a vessel over ``t_window = (t0, t1)``: the
    trapezoid time average of ``Q`` over the steps of the window (its ends rounded inward to
    steps), NaN = not measured.

    >>> import tg1d
    >>> tg1d.MeanFlow(z=0.5, t_window=(2.0, 3.0), value=85.0, weight=0.1).value
    85.0
    """

    def __new__(
        cls,
        z: float,
        t_window: Tuple[float, float],
        value: float,
        weight: Optional[float] = None,
        vessel: Optional[str] = None,
    ) -> MeanFlow: ...
    @property
    def z(self) -> float: ...
    @property
    def t_window(self) -> Tuple[float, float]: ...
    @property
    def value(self) -> float: ...
    @property
    def weight(self) -> float: ...
    @property
    def vessel(self) -> Optional[str]: ...
    def __reduce__(self) -> Tuple[Any, Tuple[Any, ...]]: ...

@final
class FlowSplit:
    """Flow split: the mean flow at ``z`` of ``vessel`` divided by the mean flow at
    ``reference_z`` of ``reference_vessel`` (None: the same vessel), both over ``t_window``,
    NaN = not measured. The misfit is ``1/2 weight^2 (fraction_model - fraction)^2``.

    >>> import tg1d
    >>> s = tg1d.FlowSplit(z=0.5, reference_z=1.0, t_window=(2.0, 3.0), fraction=0.45,
    ...                    vessel="iliac_L", reference_vessel="aorta")
    >>> s.fraction, s.reference_vessel
    (0.45, 'aorta')
    """

    def __new__(
        cls,
        z: float,
        reference_z: float,
        t_window: Tuple[float, float],
        fraction: float,
        weight: Optional[float] = None,
        vessel: Optional[str] = None,
        reference_vessel: Optional[str] = None,
    ) -> FlowSplit: ...
    @property
    def z(self) -> float: ...
    @property
    def reference_z(self) -> float: ...
    @property
    def t_window(self) -> Tuple[float, float]: ...
    @property
    def fraction(self) -> float: ...
    @property
    def weight(self) -> float: ...
    @property
    def vessel(self) -> Optional[str]: ...
    @property
    def reference_vessel(self) -> Optional[str]: ...
    def __reduce__(self) -> Tuple[Any, Tuple[Any, ...]]: ...

_ObsItem = Union[Observations, CuffPressure, MeanFlow, FlowSplit]

@final
class Misfit:
    def __new__(cls, J: float, J_rel: float, explained: float) -> Misfit: ...
    @property
    def J(self) -> float: ...
    @property
    def J_rel(self) -> float: ...
    @property
    def explained(self) -> float: ...
    def __reduce__(self) -> Tuple[Any, Tuple[float, float, float]]: ...

@final
class Simulation:
    def __new__(
        cls,
        t: _ArrayLike,
        z: _ArrayLike,
        area: _ArrayLike,
        flux: _ArrayLike,
        pressure: _ArrayLike,
        steps: Optional[_ArrayLike] = None,
    ) -> Simulation: ...
    @property
    def t(self) -> _F64: ...
    @property
    def z(self) -> _F64: ...
    @property
    def area(self) -> _F64: ...
    @property
    def flux(self) -> _F64: ...
    @property
    def pressure(self) -> _F64: ...
    @property
    def steps(self) -> npt.NDArray[np.int64]: ...
    def __reduce__(self) -> Tuple[Any, Tuple[Any, ...]]: ...

@final
class Reflection:
    def __new__(cls, rt: Optional[float] = None) -> Reflection: ...
    @property
    def rt(self) -> float: ...
    def __reduce__(self) -> Tuple[Any, Tuple[float]]: ...

@final
class Junction:
    def __new__(
        cls,
        parents: Optional[Sequence[str]] = None,
        children: Optional[Sequence[str]] = None,
        pressure: Optional[str] = None,
    ) -> Junction: ...
    @property
    def parents(self) -> List[str]: ...
    @property
    def children(self) -> List[str]: ...
    @property
    def pressure(self) -> str: ...
    def __reduce__(self) -> Tuple[Any, Tuple[Any, ...]]: ...

@final
class Network:
    def __new__(
        cls,
        vessels: Dict[str, Vessel],
        junctions: Optional[Sequence[Junction]] = None,
        inlets: Optional[Dict[str, Any]] = None,
        outlets: Optional[Dict[str, Any]] = None,
    ) -> Network: ...
    @property
    def names(self) -> List[str]: ...
    @property
    def vessels(self) -> Dict[str, Vessel]: ...
    @property
    def junctions(self) -> List[Junction]: ...
    @property
    def inlets(self) -> Dict[str, Any]: ...
    @property
    def outlets(self) -> Dict[str, Any]: ...
    def __len__(self) -> int: ...
    def __reduce__(self) -> Tuple[Any, Tuple[str, str]]: ...

@final
class NetworkSimulation:
    @property
    def t(self) -> _F64: ...
    @property
    def steps(self) -> Any: ...
    @property
    def names(self) -> List[str]: ...
    def __getitem__(self, name: str, /) -> Simulation: ...
    def __len__(self) -> int: ...

@final
class Problem:
    def __new__(
        cls,
        vessel: Union[Vessel, Network],
        inlet: Optional[_Condition] = None,
        outlet: Optional[_Condition] = None,
        dt: Optional[float] = None,
        n_steps: Optional[int] = None,
        initial: Optional[Any] = None,
        memory_budget: Optional[int] = None,
    ) -> Problem: ...
    def simulate(self, every: Optional[int] = None) -> Any: ...
    def misfit(self, obs: Union[_ObsItem, Sequence[_ObsItem]]) -> Misfit: ...
    @overload
    def gradient(
        self,
        obs: Union[_ObsItem, Sequence[_ObsItem]],
        wrt: Optional[Union[str, Sequence[str]]] = None,
        return_stats: Optional[Literal[False]] = None,
    ) -> Tuple[float, Dict[str, _F64]]: ...
    @overload
    def gradient(
        self,
        obs: Union[_ObsItem, Sequence[_ObsItem]],
        wrt: Optional[Union[str, Sequence[str]]],
        return_stats: Literal[True],
    ) -> Tuple[float, Dict[str, _F64], Dict[str, Any]]: ...
    @overload
    def gradient(
        self,
        obs: Union[_ObsItem, Sequence[_ObsItem]],
        wrt: Optional[Union[str, Sequence[str]]] = None,
        *,
        return_stats: Literal[True],
    ) -> Tuple[float, Dict[str, _F64], Dict[str, Any]]: ...
    @property
    def network(self) -> Optional[Network]: ...
    def get_param(self, name: str) -> _F64: ...
    def with_params(self, **values: Any) -> Problem: ...
    @property
    def vessel(self) -> Vessel: ...
    @property
    def inlet(self) -> _Condition: ...
    @property
    def outlet(self) -> _Condition: ...
    @property
    def dt(self) -> float: ...
    @property
    def n_steps(self) -> int: ...
    @property
    def t_end(self) -> float: ...
    @property
    def z(self) -> _F64: ...
    @property
    def initial(self) -> Optional[Any]: ...
    @property
    def memory_budget(self) -> Optional[int]: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str) -> Problem: ...
    def __reduce__(self) -> Tuple[Any, Tuple[str, str]]: ...
    def periodic(
        self,
        *,
        tol_mmhg: Optional[float] = 1.0,
        rtol: Optional[float] = None,
        max_cycles: int = 50,
        every: Optional[int] = None,
        progress: bool = False,
        callback: Optional[Callable[[Dict[str, Any]], Any]] = None,
        require_converged: bool = False,
        anderson: int = 0,
    ) -> PeriodicResult:
        """Run cycle after cycle, each from the end of the one before, until the change from one
        cycle to the next is below the tolerance at every vessel (docs/model.md section 9, "The
        periodic state").

        The cycle is the period ``T`` of the periodic boundary samples (every sampled condition
        periodic, one period for all; ``T / dt`` a whole number of steps); the problem's
        ``n_steps`` is not used. Criteria, per vessel, cycle ``k`` against ``k - 1``:
        ``tol_mmhg``: ``max |P_k - P_{k-1}|`` over the kept instants (``every``) and every node,
        in mmHg (None turns it off); ``rtol``: the relative change of the state at the cycle's
        start, ``max(|dA| / A0, |dQ| / max|Q|)``. All given criteria must pass at every vessel.

        ``progress=True`` writes a line per cycle to stderr; ``callback(info)`` gets a dict
        (``cycle``, ``max_cycles``, ``vessel``, ``dp_max_mmhg``, ``rel``, ``ratio``,
        ``converged``, ``accelerated``, ``seconds``, ``elapsed``) after every cycle and may raise StopIteration to
        stop (status ``"stopped"``). At ``max_cycles`` the result has ``converged == False``
        (status ``"max_cycles"``), or, with ``require_converged=True``, NotPeriodicError is
        raised. A state error in a cycle keeps its class and gains the attribute ``cycle``.

        ``anderson=m`` (0: off; at most 20) starts a cycle, once two have been run, from
        Anderson's mix of the last ``m + 1`` cycles instead of the end of the one before: the
        slow modes (the Windkessels' discharge) go in a few cycles, which pays for tight
        tolerances (ADAN56 to 0.01 mmHg: 6 cycles against 13 plain; at openBF's 1 mmHg both
        take 5, and Anderson's state changes by 0.014 mmHg over one more cycle, the plain one's
        by 0.48). A mixed cycle is flagged (``accelerated`` in the callback's dict and
        in ``report[name]["history"]``), its change is from its start to its end, and it never
        ends the run: the last cycle always continues the one before, so the criteria mean what
        they mean without acceleration.

        >>> from tg1d.examples.bifurcation import bifurcation
        >>> problem = bifurcation()               # three vessels, RCR outlets, from rest
        >>> res = problem.periodic(tol_mmhg=0.5)
        >>> res.converged, res.cycles, res.slowest
        (True, 9, 'c1')
        >>> print(res.table(limit=1), end="")     # doctest: +ELLIPSIS
        periodic after 9 cycles (max |dP| < 0.5 mmHg); the last vessel to get there: 'c1' ...
        vessel  max|dP| mmHg    at z cm    at t s  rms mid mmHg  rel change     x tol  met at    rate  to go
        c1            0.4265      2.000    0.0000        0.3154    3.460e-4     0.853       9   0.509      0
        ... 2 more vessels
        >>> again = tg1d.Problem(problem.network, dt=problem.dt, n_steps=res.steps_per_cycle,
        ...                      initial=res.initial)
        >>> again == res.problem
        True
        """
        ...

@final
class PeriodicResult:
    """The result of ``Problem.periodic``."""
    @property
    def converged(self) -> bool: ...
    @property
    def status(self) -> str:
        """``"converged"``, ``"max_cycles"`` or ``"stopped"``."""
    @property
    def cycles(self) -> int: ...
    @property
    def message(self) -> str: ...
    @property
    def period(self) -> float: ...
    @property
    def steps_per_cycle(self) -> int: ...
    @property
    def every(self) -> int: ...
    @property
    def tol_mmhg(self) -> Optional[float]: ...
    @property
    def rtol(self) -> Optional[float]: ...
    @property
    def anderson(self) -> int:
        """Anderson's memory (0: off)."""
    @property
    def fallbacks(self) -> int:
        """Anderson's mixes given up (an area <= 0, or a cycle that failed from the mix): the
        cycle was run again from the end of the one before."""
    @property
    def seconds(self) -> float: ...
    @property
    def cycle_seconds(self) -> _F64: ...
    @property
    def changes(self) -> _F64: ...
    @property
    def initial(self) -> Any:
        """The periodic state (the end of the last cycle): ``(area, flux)`` for one vessel, a
        dict name -> ``(area, flux)`` for a network; give it as ``initial=`` to a Problem."""
    @property
    def problem(self) -> Problem:
        """One cycle from ``initial`` (the next cycle)."""
    @property
    def simulation(self) -> Any:
        """The last cycle run, kept every ``every`` steps (Simulation or NetworkSimulation)."""
    @property
    def names(self) -> List[str]: ...
    @property
    def limiting(self) -> str:
        """The vessel farthest from its tolerance at the last cycle."""
    @property
    def slowest(self) -> str:
        """The vessel that met the criteria last (one still failing counts as the latest)."""
    @property
    def report(self) -> Dict[str, Dict[str, Any]]:
        """Per vessel at the last cycle: ``dp_max_mmhg``, ``dp_node``, ``dp_z``, ``dp_t``,
        ``dp_rms_mid_mmhg`` (openBF's measure), ``rel``, ``ratio`` (below 1 passes), ``met_at``,
        ``rate``, ``cycles_to_go``, and ``history`` (arrays over the cycles)."""
    def table(self, limit: Optional[int] = None) -> str:
        """The per-vessel table at the last cycle, worst first."""
    def check_converged(self) -> None:
        """Raise NotPeriodicError unless converged."""

def _from_json(kind: str, state: str) -> Any: ...

# -- estimation (low level: tg1d.estimate wraps it) ------------------------------------------

# options (keyword arguments): max_iter, gtol, ftol, maxcor, maxls, global_search,
# regularization, memory_budget; one parser for both functions: an option not given takes its
# default, None means the default (global_search: no scan; regularization: none; memory_budget:
# the core's default budget, while not giving it means the problem's)
# `obs`: one Observations, or on a network a sequence of them (each naming its vessel);
# `params` names: single-vessel names, or "<vessel>.<name>" on a network
def estimate(
    problem: Problem,
    obs: Union[_ObsItem, Sequence[_ObsItem]],
    params: Dict[str, Tuple[Any, Any]],
    x0: Optional[Union[Dict[str, Any], _ArrayLike]] = None,
    max_iter: Optional[int] = None,
    callback: Optional[Callable[[Dict[str, Any]], Any]] = None,
    scan_progress: Optional[bool] = None,
    **options: Any,
) -> Dict[str, Any]: ...

# items: (problem, obs, params, x0) tuples, single-vessel and network problems mixed; the
# results bitwise those of `estimate` item by item, whatever `threads`
def estimate_batch(
    items: List[
        Tuple[Problem, Union[Observations, Sequence[Observations]], Dict[str, Tuple[Any, Any]], Any]
    ],
    threads: Optional[int] = None,
    return_errors: Optional[bool] = None,
    progress: Optional[bool] = None,
    **options: Any,
) -> List[Any]: ...

# -- the reference problem of SPEC section 7 ------------------------------------------------

@final
class Truth:
    @property
    def t(self) -> _F64: ...
    @property
    def q_in(self) -> _F64: ...
    @property
    def p_out(self) -> _F64: ...
    @property
    def z_sections(self) -> _F64: ...
    @property
    def t_instants(self) -> _F64: ...
    @property
    def area(self) -> _F64: ...
    @property
    def flux(self) -> _F64: ...
    @property
    def beta1(self) -> float: ...
    @property
    def refine(self) -> int: ...
    def problem(self) -> Problem: ...
    def estimation_problem(self, beta: Optional[float] = None) -> Problem: ...
    def observations(
        self,
        sections: Optional[int] = None,
        instants: Optional[int] = None,
        noise: Optional[float] = None,
        seed: Optional[int] = None,
    ) -> Observations: ...

def reference_truth(beta1: Optional[float] = None, refine: Optional[int] = None) -> Truth: ...
def release_snapshot_buffer() -> None: ...
def cpu_level() -> str: ...
def set_threads(n: Optional[int] = None) -> None: ...
def threads() -> int: ...
def load_openbf(
    path: Any, dt: Optional[float] = None, n_cycles: Optional[int] = None, mesh: Optional[str] = None
) -> Problem: ...
def identifiability(
    problem: Problem,
    obs: Union[_ObsItem, Sequence[_ObsItem]],
    params: Union[str, Sequence[str]],
    *,
    noise: Dict[str, float],
    periodic: Optional[bool] = None,
    periodic_rtol: Optional[float] = None,
) -> Dict[str, Any]:
    """``periodic=True``: the analysis at the cycle from the periodic state (found to the relative
    change ``periodic_rtol``, default 1e-10), its columns through that state."""
def study_row(
    truth: Truth,
    sections: int,
    instants: int,
    start: Optional[float] = None,
    noise: Optional[float] = None,
    seed: Optional[int] = None,
    **options: Any,
) -> Tuple[Dict[str, Any], Dict[str, Any]]: ...
