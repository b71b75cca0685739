"""tg1d: a 1-D blood-flow model, its exact discrete adjoint, and parameter estimation.

The numerics live in the Rust core (``tg1d-core``); this package is a thin layer over the
extension module ``tg1d._tg1d``. All arrays are NumPy float64, CGS units.

>>> import numpy as np, tg1d
>>> v = tg1d.Vessel(length=4.0, n_elements=128, start=0.5, area0=np.pi * 0.25, beta=1.87e5)
>>> v.z.shape
(129,)
"""

from ._tg1d import (
    BETA_BOUNDS,
    BETA_PRIOR,
    BETA_START,
    BETA_TRUE,
    CFL_LIMIT,
    DEFAULT_FRICTION,
    DEFAULT_SHARPNESS,
    MMHG,
    PARAM_NAMES,
    SAMPLINGS,
    Area,
    CflError,
    CuffPressure,
    DataError,
    EstimationError,
    FlowSplit,
    Flux,
    InputError,
    InputTypeError,
    Junction,
    JunctionError,
    MeanFlow,
    Misfit,
    NegativeAreaError,
    Network,
    NetworkSimulation,
    NonFiniteError,
    NonReflecting,
    NotPeriodicError,
    Observations,
    PeriodicResult,
    Pressure,
    Problem,
    Reflection,
    Simulation,
    SupercriticalError,
    Tg1dError,
    Truth,
    Vessel,
    WallLawError,
    Windkessel,
    __version__,
    cpu_level,
    identifiability,
    load_openbf,
    reference_truth,
    release_snapshot_buffer,
)
from ._result import EstimateResult, estimate, estimate_batch, load_result
from .study import run_study, study_row

__all__ = [
    # model
    "Vessel",
    "Flux",
    "Pressure",
    "Area",
    "NonReflecting",
    "Windkessel",
    "Reflection",
    "Problem",
    "Simulation",
    # networks
    "Network",
    "Junction",
    "NetworkSimulation",
    "PeriodicResult",
    "identifiability",
    "load_openbf",
    "Observations",
    "CuffPressure",
    "MeanFlow",
    "FlowSplit",
    "DEFAULT_SHARPNESS",
    "MMHG",
    "Misfit",
    # estimation
    "estimate",
    "estimate_batch",
    "EstimateResult",
    "load_result",
    # the reference problem of SPEC section 7
    "Truth",
    "reference_truth",
    "run_study",
    "study_row",
    "BETA_TRUE",
    "BETA_START",
    "BETA_PRIOR",
    "BETA_BOUNDS",
    "SAMPLINGS",
    "CFL_LIMIT",
    "DEFAULT_FRICTION",
    "PARAM_NAMES",
    # memory
    "release_snapshot_buffer",
    "cpu_level",
    # errors
    "Tg1dError",
    "InputError",
    "InputTypeError",
    "DataError",
    "NegativeAreaError",
    "NonFiniteError",
    "SupercriticalError",
    "CflError",
    "WallLawError",
    "EstimationError",
    "JunctionError",
    "NotPeriodicError",
    "__version__",
]
