//! The exception hierarchy of `tg1d` and the one mapping from the core error onto it.
//!
//! `tg1d.Tg1dError(ValueError)` is the root; each variant of [`tg1d_core::Tg1dError`] has its
//! own subclass. The orphan rule forbids `impl From<CoreError> for PyErr` here, so the binding
//! has its one error type [`Error`] (a core error, or a Python exception already raised), which
//! both `?` on a core result and `?` on a pyo3 result produce, and which converts into the
//! Python exception through [`to_pyerr`].

use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyType;
use tg1d_core::Tg1dError as CoreError;

create_exception!(
    tg1d,
    Tg1dError,
    PyValueError,
    "Root of every error tg1d raises for bad input or an impossible state (a ValueError)."
);
create_exception!(
    tg1d,
    InputError,
    Tg1dError,
    "An argument is out of its domain: wrong shape, NaN, negative, unknown name..."
);
create_exception!(
    tg1d,
    DataError,
    Tg1dError,
    "Boundary data or observations do not fit the run (unsorted, too short, too few samples)."
);
create_exception!(
    tg1d,
    NegativeAreaError,
    Tg1dError,
    "The area became non-positive during a run (the vessel emptied)."
);
create_exception!(
    tg1d,
    NonFiniteError,
    Tg1dError,
    "An area or flux became NaN or infinite during a run (the scheme blew up)."
);
create_exception!(
    tg1d,
    SupercriticalError,
    Tg1dError,
    "The flow became supercritical (|u| reached the wave speed)."
);
create_exception!(
    tg1d,
    CflError,
    Tg1dError,
    "The time step exceeds the stability (CFL) limit of the scheme."
);
create_exception!(
    tg1d,
    WallLawError,
    Tg1dError,
    "A boundary pressure makes the wall law undefined (p <= Pext - beta0)."
);
create_exception!(
    tg1d,
    EstimationError,
    Tg1dError,
    "Misuse of the optimizer or a failure of the estimation."
);
create_exception!(
    tg1d,
    JunctionError,
    Tg1dError,
    "The Newton iteration of a network junction did not converge (attributes: junction, step, iterations, residual)."
);

create_exception!(
    tg1d,
    NotPeriodicError,
    Tg1dError,
    "A run to the periodic state reached max_cycles above its tolerance (attributes: cycles, vessel, change, tol)."
);

/// The Python class an error maps onto.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// `tg1d.InputError`
    Input,
    /// `tg1d.DataError`
    Data,
    /// `tg1d.NegativeAreaError`
    NegativeArea,
    /// `tg1d.NonFiniteError`
    NonFinite,
    /// `tg1d.SupercriticalError`
    Supercritical,
    /// `tg1d.CflError`
    Cfl,
    /// `tg1d.WallLawError`
    WallLaw,
    /// `tg1d.EstimationError`
    Estimation,
    /// `tg1d.JunctionError`
    Junction,
    /// `tg1d.NotPeriodicError`
    NotPeriodic,
    /// `tg1d.Tg1dError` (a variant added to the core after this binding)
    Other,
    /// Python's `KeyboardInterrupt` (the run was stopped by Ctrl-C: the core's `Interrupted`)
    Interrupted,
    /// Python's `MemoryError` (a large buffer could not be allocated: `OutOfMemory`)
    Memory,
}

impl Kind {
    /// The Python class name.
    pub fn class_name(self) -> &'static str {
        match self {
            Kind::Input => "InputError",
            Kind::Data => "DataError",
            Kind::NegativeArea => "NegativeAreaError",
            Kind::NonFinite => "NonFiniteError",
            Kind::Supercritical => "SupercriticalError",
            Kind::Cfl => "CflError",
            Kind::WallLaw => "WallLawError",
            Kind::Estimation => "EstimationError",
            Kind::Junction => "JunctionError",
            Kind::NotPeriodic => "NotPeriodicError",
            Kind::Other => "Tg1dError",
            Kind::Interrupted => "KeyboardInterrupt",
            Kind::Memory => "MemoryError",
        }
    }

    /// The Python class.
    pub fn py_type(self, py: Python<'_>) -> Bound<'_, PyType> {
        match self {
            Kind::Input => py.get_type::<InputError>(),
            Kind::Data => py.get_type::<DataError>(),
            Kind::NegativeArea => py.get_type::<NegativeAreaError>(),
            Kind::NonFinite => py.get_type::<NonFiniteError>(),
            Kind::Supercritical => py.get_type::<SupercriticalError>(),
            Kind::Cfl => py.get_type::<CflError>(),
            Kind::WallLaw => py.get_type::<WallLawError>(),
            Kind::Estimation => py.get_type::<EstimationError>(),
            Kind::Junction => py.get_type::<JunctionError>(),
            Kind::NotPeriodic => py.get_type::<NotPeriodicError>(),
            Kind::Other => py.get_type::<Tg1dError>(),
            Kind::Interrupted => py.get_type::<pyo3::exceptions::PyKeyboardInterrupt>(),
            Kind::Memory => py.get_type::<pyo3::exceptions::PyMemoryError>(),
        }
    }
}

/// The one mapping: which Python class each core variant raises.
pub fn kind(e: &CoreError) -> Kind {
    match e {
        CoreError::Input { .. } => Kind::Input,
        CoreError::Data { .. } => Kind::Data,
        CoreError::NegativeArea { .. } => Kind::NegativeArea,
        CoreError::NonFinite { .. } => Kind::NonFinite,
        CoreError::Supercritical { .. } => Kind::Supercritical,
        CoreError::Cfl { .. } => Kind::Cfl,
        CoreError::WallLaw { .. } => Kind::WallLaw,
        CoreError::Estimation(_) => Kind::Estimation,
        CoreError::Junction { .. } => Kind::Junction,
        CoreError::Interrupted => Kind::Interrupted,
        CoreError::OutOfMemory { .. } => Kind::Memory,
        // an error inside one vessel of a network: the class of the error itself
        CoreError::InVessel { source, .. } => kind(source),
        // an error in one cycle of a run to the periodic state: likewise
        CoreError::InCycle { source, .. } => kind(source),
        CoreError::NotPeriodic { .. } => Kind::NotPeriodic,
        // the core enum is #[non_exhaustive]
        _ => Kind::Other,
    }
}

/// A value attached to the Python exception as an attribute.
#[derive(Clone, Debug, PartialEq)]
pub enum Attr {
    /// an integer (node, step)
    Int(usize),
    /// a float (time, value)
    Float(f64),
    /// a string (quantity, place, name)
    Str(String),
}

/// The structured fields of an error, set as attributes of the exception
/// (`err.node`, `err.step`, `err.dt_max`, ...).
pub fn attributes(e: &CoreError) -> Vec<(&'static str, Attr)> {
    use Attr::{Float, Int, Str};
    match e {
        CoreError::Input { name, .. } | CoreError::Data { name, .. } => {
            vec![("name", Str(name.clone()))]
        }
        CoreError::NegativeArea {
            node,
            z,
            step,
            t,
            value,
        } => vec![
            ("node", Int(*node)),
            ("z", Float(*z)),
            ("step", Int(*step)),
            ("t", Float(*t)),
            ("value", Float(*value)),
        ],
        CoreError::NonFinite {
            quantity,
            node,
            step,
            t,
            value,
        } => vec![
            ("quantity", Str((*quantity).to_string())),
            ("node", Int(*node)),
            ("step", Int(*step)),
            ("t", Float(*t)),
            ("value", Float(*value)),
        ],
        CoreError::Supercritical {
            node,
            step,
            t,
            speed,
            lambda1,
            lambda2,
        } => vec![
            ("node", Int(*node)),
            ("step", Int(*step)),
            ("t", Float(*t)),
            ("speed", Float(*speed)),
            ("lambda1", Float(*lambda1)),
            ("lambda2", Float(*lambda2)),
        ],
        CoreError::Cfl {
            cfl,
            limit,
            node,
            step,
            dt,
            dt_max,
        } => vec![
            ("cfl", Float(*cfl)),
            ("limit", Float(*limit)),
            ("node", Int(*node)),
            ("step", Int(*step)),
            ("dt", Float(*dt)),
            ("dt_max", Float(*dt_max)),
        ],
        CoreError::WallLaw {
            place,
            step,
            pressure,
            beta0,
            base,
        } => vec![
            ("place", Str((*place).to_string())),
            ("step", Int(*step)),
            ("pressure", Float(*pressure)),
            ("beta0", Float(*beta0)),
            ("base", Float(*base)),
        ],
        CoreError::Junction {
            junction,
            step,
            iterations,
            residual,
            ..
        } => vec![
            ("junction", Str(junction.clone())),
            ("step", Int(*step)),
            ("iterations", Int(*iterations)),
            ("residual", Float(*residual)),
        ],
        CoreError::OutOfMemory { what, bytes, .. } => {
            vec![("what", Str(what.clone())), ("bytes", Int(*bytes))]
        }
        CoreError::InVessel { vessel, source } => {
            let mut a = attributes(source);
            a.push(("vessel", Str(vessel.clone())));
            a
        }
        CoreError::InCycle { cycle, source } => {
            let mut a = attributes(source);
            a.push(("cycle", Int(*cycle)));
            a
        }
        CoreError::NotPeriodic {
            cycles,
            vessel,
            change,
            tol,
            ..
        } => vec![
            ("cycles", Int(*cycles)),
            ("vessel", Str(vessel.clone())),
            ("change", Float(*change)),
            ("tol", Float(*tol)),
        ],
        _ => Vec::new(),
    }
}

/// The core error, converted to the Python exception of its [`Kind`] with the message of the
/// core and its fields as attributes.
pub fn to_pyerr(e: CoreError) -> PyErr {
    to_pyerr_at(e, None)
}

/// [`to_pyerr`] with `prefix: ` before the message (e.g. the item of a batch), the attributes
/// kept.
pub fn to_pyerr_at(e: CoreError, prefix: Option<&str>) -> PyErr {
    Python::attach(|py| {
        let k = kind(&e);
        let msg = match prefix {
            Some(p) => format!("{p}: {e}"),
            None => e.to_string(),
        };
        let err = match k {
            Kind::Input => InputError::new_err(msg),
            Kind::Data => DataError::new_err(msg),
            Kind::NegativeArea => NegativeAreaError::new_err(msg),
            Kind::NonFinite => NonFiniteError::new_err(msg),
            Kind::Supercritical => SupercriticalError::new_err(msg),
            Kind::Cfl => CflError::new_err(msg),
            Kind::WallLaw => WallLawError::new_err(msg),
            Kind::Estimation => EstimationError::new_err(msg),
            Kind::Junction => JunctionError::new_err(msg),
            Kind::NotPeriodic => NotPeriodicError::new_err(msg),
            Kind::Other => Tg1dError::new_err(msg),
            Kind::Interrupted => pyo3::exceptions::PyKeyboardInterrupt::new_err(msg),
            Kind::Memory => pyo3::exceptions::PyMemoryError::new_err(msg),
        };
        let value = err.value(py);
        for (name, a) in attributes(&e) {
            // attributes are a convenience: a failure to set one must not hide the error
            let _ = match a {
                Attr::Int(v) => value.setattr(name, v),
                Attr::Float(v) => value.setattr(name, v),
                Attr::Str(v) => value.setattr(name, v),
            };
        }
        err
    })
}

/// The binding's one error type: what every binding function returns, what `?` makes of a
/// core error and of a pyo3 error alike.
#[derive(Debug)]
pub enum Error {
    /// a core error (bad input found by the binding is one too: [`input_err`])
    Core(CoreError),
    /// an argument of the wrong type, found by the binding ([`type_err`]): an `Input` error
    /// raised as `tg1d.InputTypeError` (an `InputError` that is also a `TypeError`)
    Type(CoreError),
    /// a Python exception (raised by Python code the binding called, or by pyo3)
    Py(PyErr),
}

/// The binding's result.
pub type Result<T> = std::result::Result<T, Error>;

impl From<CoreError> for Error {
    fn from(e: CoreError) -> Self {
        Error::Core(e)
    }
}

impl From<PyErr> for Error {
    fn from(e: PyErr) -> Self {
        Error::Py(e)
    }
}

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        match e {
            Error::Core(e) => to_pyerr(e),
            Error::Type(e) => type_pyerr(e, None),
            Error::Py(e) => e,
        }
    }
}

impl Error {
    /// The Python exception with `prefix: ` before a core error's message (its class and
    /// attributes kept); a Python exception as it is.
    pub fn into_pyerr_at(self, prefix: &str) -> PyErr {
        match self {
            Error::Core(e) => to_pyerr_at(e, Some(prefix)),
            Error::Type(e) => type_pyerr(e, Some(prefix)),
            Error::Py(e) => e,
        }
    }
}

/// Bad input found by the binding before calling the core (shapes, dtypes, names): the same
/// message format and class as the core's `Input` variant.
pub fn input_err(name: impl Into<String>, reason: impl Into<String>) -> Error {
    Error::Core(CoreError::input(name, reason))
}

/// An argument of the wrong type (a str for a flag, an int for a name, a list for a dict...):
/// the message and attribute of an [`input_err`], raised as `tg1d.InputTypeError`, so that
/// both `except TypeError` and `except tg1d.InputError` (a `ValueError`) catch it.
pub fn type_err(name: impl Into<String>, reason: impl Into<String>) -> Error {
    Error::Type(CoreError::input(name, reason))
}

static INPUT_TYPE_ERROR: pyo3::sync::PyOnceLock<Py<PyType>> = pyo3::sync::PyOnceLock::new();

/// `tg1d.InputTypeError(InputError, TypeError)`, made once (pyo3's `create_exception!` takes a
/// single base).
fn input_type_error(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    INPUT_TYPE_ERROR
        .get_or_try_init(py, || {
            let bases = pyo3::types::PyTuple::new(
                py,
                [
                    py.get_type::<InputError>().into_any(),
                    py.get_type::<pyo3::exceptions::PyTypeError>().into_any(),
                ],
            )?;
            let ns = pyo3::types::PyDict::new(py);
            ns.set_item("__module__", "tg1d")?;
            ns.set_item(
                "__doc__",
                "An argument of the wrong type (an InputError that is also a TypeError).",
            )?;
            let cls = py
                .get_type::<PyType>()
                .call1(("InputTypeError", bases, ns))?
                .cast_into::<PyType>()?;
            Ok(cls.unbind())
        })
        .map(|c| c.bind(py))
}

fn type_pyerr(e: CoreError, prefix: Option<&str>) -> PyErr {
    Python::attach(|py| {
        let msg = match prefix {
            Some(p) => format!("{p}: {e}"),
            None => e.to_string(),
        };
        let made = input_type_error(py).and_then(|cls| {
            let v = cls.call1((msg,))?;
            for (name, a) in attributes(&e) {
                if let Attr::Str(s) = a {
                    v.setattr(name, s)?;
                }
            }
            Ok(PyErr::from_value(v))
        });
        // the class cannot fail to build; should it, the InputError of the same message
        made.unwrap_or_else(|_| to_pyerr_at(e, prefix))
    })
}

/// Register the exception classes in the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Tg1dError", py.get_type::<Tg1dError>())?;
    m.add("InputTypeError", input_type_error(py)?)?;
    for k in ALL_KINDS {
        if k != Kind::Other {
            m.add(k.class_name(), k.py_type(py))?;
        }
    }
    Ok(())
}

/// Every kind of tg1d's own classes, for registration and tests (`Interrupted` and `Memory`
/// raise Python's built-in `KeyboardInterrupt` and `MemoryError`).
pub const ALL_KINDS: [Kind; 11] = [
    Kind::Input,
    Kind::Data,
    Kind::NegativeArea,
    Kind::NonFinite,
    Kind::Supercritical,
    Kind::Cfl,
    Kind::WallLaw,
    Kind::Estimation,
    Kind::Junction,
    Kind::NotPeriodic,
    Kind::Other,
];

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> Vec<(CoreError, Kind)> {
        vec![
            (CoreError::input("area0", "must be > 0"), Kind::Input),
            (CoreError::data("inlet flux", "unsorted"), Kind::Data),
            (
                CoreError::NegativeArea {
                    node: 3,
                    z: 0.5,
                    step: 7,
                    t: 7e-5,
                    value: -1.0,
                },
                Kind::NegativeArea,
            ),
            (
                CoreError::NonFinite {
                    quantity: "flux",
                    node: 1,
                    step: 2,
                    t: 2e-5,
                    value: f64::NAN,
                },
                Kind::NonFinite,
            ),
            (
                CoreError::Supercritical {
                    node: 4,
                    step: 9,
                    t: 9e-5,
                    speed: 500.0,
                    lambda1: 900.0,
                    lambda2: 1.0,
                },
                Kind::Supercritical,
            ),
            (
                CoreError::Cfl {
                    cfl: 0.9,
                    limit: 0.577,
                    node: 0,
                    step: 0,
                    dt: 1e-4,
                    dt_max: 4e-5,
                },
                Kind::Cfl,
            ),
            (
                CoreError::WallLaw {
                    place: "inlet",
                    step: 1,
                    pressure: -1e6,
                    beta0: 2.9e5,
                    base: -2.4,
                },
                Kind::WallLaw,
            ),
            (
                CoreError::Estimation("no parameter".into()),
                Kind::Estimation,
            ),
            (
                CoreError::NotPeriodic {
                    cycles: 5,
                    vessel: "aorta".into(),
                    quantity: "mmHg".into(),
                    change: 2.5,
                    tol: 1.0,
                    hint: String::new(),
                },
                Kind::NotPeriodic,
            ),
        ]
    }

    #[test]
    fn every_variant_has_its_class() {
        let s = samples();
        for (e, k) in &s {
            assert_eq!(kind(e), *k, "{e}");
        }
        // the classes are distinct
        let mut names: Vec<&str> = s.iter().map(|(_, k)| k.class_name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), s.len());
    }

    #[test]
    fn located_errors_carry_their_place() {
        let e = CoreError::Cfl {
            cfl: 0.9,
            limit: 0.577,
            node: 5,
            step: 0,
            dt: 1e-4,
            dt_max: 4e-5,
        };
        let a = attributes(&e);
        assert!(a.contains(&("node", Attr::Int(5))));
        assert!(a.contains(&("dt_max", Attr::Float(4e-5))));
        let e = CoreError::input("beta", "x");
        assert_eq!(attributes(&e), vec![("name", Attr::Str("beta".into()))]);
        let e = CoreError::Estimation("x".into());
        assert!(attributes(&e).is_empty());
        // an error in a vessel in a cycle: the class of the error, its place, vessel and cycle
        let e = CoreError::InCycle {
            cycle: 3,
            source: Box::new(CoreError::InVessel {
                vessel: "aorta".into(),
                source: Box::new(CoreError::Cfl {
                    cfl: 0.9,
                    limit: 0.577,
                    node: 5,
                    step: 0,
                    dt: 1e-4,
                    dt_max: 4e-5,
                }),
            }),
        };
        assert_eq!(kind(&e), Kind::Cfl);
        let a = attributes(&e);
        assert!(a.contains(&("node", Attr::Int(5))));
        assert!(a.contains(&("vessel", Attr::Str("aorta".into()))));
        assert!(a.contains(&("cycle", Attr::Int(3))));
    }

    /// The Python side of the mapping: class, base classes, message and attributes (needs the
    /// interpreter the crate was built against, as `cargo test` links libpython).
    #[test]
    fn python_exceptions_have_the_mapped_class() {
        Python::initialize();
        Python::attach(|py| {
            for (e, k) in samples() {
                let msg = e.to_string();
                let err = to_pyerr(e);
                assert!(err.get_type(py).is(k.py_type(py)), "{msg}");
                assert!(err.is_instance_of::<Tg1dError>(py));
                assert!(err.is_instance_of::<PyValueError>(py));
                assert_eq!(err.value(py).to_string(), msg);
            }
            let err = to_pyerr(CoreError::Cfl {
                cfl: 0.9,
                limit: 0.577,
                node: 5,
                step: 2,
                dt: 1e-4,
                dt_max: 4e-5,
            });
            let v = err.value(py);
            let node: usize = v
                .getattr("node")
                .and_then(|n| n.extract())
                .unwrap_or(usize::MAX);
            let dt_max: f64 = v
                .getattr("dt_max")
                .and_then(|n| n.extract())
                .unwrap_or(f64::NAN);
            assert_eq!(node, 5);
            assert_eq!(dt_max, 4e-5);
            let err = PyErr::from(input_err("area", "has shape (2,)"));
            assert!(err.is_instance_of::<InputError>(py));
            // a batch item's error keeps its class and attributes under the prefix
            let err = Error::from(CoreError::Cfl {
                cfl: 0.9,
                limit: 0.577,
                node: 5,
                step: 2,
                dt: 1e-4,
                dt_max: 4e-5,
            })
            .into_pyerr_at("items[3]");
            assert!(err.is_instance_of::<CflError>(py));
            let v = err.value(py);
            assert!(v.to_string().starts_with("items[3]: CFL number"), "{v}");
            let step: usize = v.getattr("step").and_then(|n| n.extract()).unwrap_or(0);
            assert_eq!(step, 2);
            let err = PyErr::from(input_err("area", "has shape (2,)"));
            assert_eq!(
                err.value(py).to_string(),
                "invalid input `area`: has shape (2,)"
            );
        });
    }

    #[test]
    fn interrupts_and_memory_errors_raise_the_builtin_classes() {
        assert_eq!(kind(&CoreError::Interrupted), Kind::Interrupted);
        let e = CoreError::out_of_memory("a trajectory", 1 << 31, "keep fewer steps");
        assert_eq!(kind(&e), Kind::Memory);
        assert!(attributes(&e).contains(&("bytes", Attr::Int(1 << 31))));
        Python::initialize();
        Python::attach(|py| {
            let err = to_pyerr(CoreError::Interrupted);
            assert!(err.is_instance_of::<pyo3::exceptions::PyKeyboardInterrupt>(py));
            let err = to_pyerr(e);
            assert!(err.is_instance_of::<pyo3::exceptions::PyMemoryError>(py));
            assert!(!err.is_instance_of::<Tg1dError>(py));
        });
    }

    #[test]
    fn class_names_are_the_exported_ones() {
        for k in ALL_KINDS {
            assert!(k.class_name().ends_with("Error"));
        }
        assert_eq!(Kind::Other.class_name(), "Tg1dError");
    }
}
