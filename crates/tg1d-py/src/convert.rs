//! NumPy <-> `Vec<f64>`: inputs are copied into owned Rust values (any array-like of real
//! numbers, cast to float64), checked for shape (and, where asked, for NaN) with messages naming
//! the argument; outputs are handed to NumPy without a copy.
//!
//! What counts as numbers is decided once, in [`owned`]: what NumPy reads as bool, integer or
//! float. Complex values, `datetime64` / `timedelta64`, strings (also `"1e5"`), and arrays of
//! Python objects are refused with an `InputError` naming the argument, never cast (NumPy's
//! cast would drop the imaginary part, read the raw ticks of a time, parse the text). A masked
//! array with masked entries is refused too, except as observation data ([`Mask::Missing`]),
//! where a masked entry is what NaN already is: not measured.

use crate::errors::{input_err, type_err, Result};
use numpy::ndarray::{Array, ArrayD, IxDyn};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayDyn, PyArrayLikeDyn};
use pyo3::prelude::*;

/// A float64 array copied out of any array-like: its values (C order) and its shape.
pub struct Owned {
    /// values in C order
    pub v: Vec<f64>,
    /// shape
    pub shape: Vec<usize>,
}

fn shape_str(shape: &[usize]) -> String {
    match shape.len() {
        0 => "() (a scalar)".to_string(),
        1 => format!("({},)", shape[0]),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// What a masked array's masked entries mean.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Mask {
    /// refused: the argument has no notion of a missing value
    Refuse,
    /// not measured (NaN), for observation data
    Missing,
}

/// Any array-like of numbers as float64 values and shape; `name` is the argument in messages.
pub fn owned(obj: &Bound<'_, PyAny>, name: &str) -> Result<Owned> {
    owned_as(obj, name, Mask::Refuse)
}

/// [`owned`] with masked entries handled as `mask` says.
pub fn owned_as(obj: &Bound<'_, PyAny>, name: &str, mask: Mask) -> Result<Owned> {
    if obj.is_none() {
        return Err(input_err(
            name,
            "is None -- give a number or an array of numbers",
        ));
    }
    let numbers = real_numbers(obj, name, mask)?;
    let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = numbers.extract().map_err(|e| {
        let ty = type_name(obj);
        type_err(
            name,
            format!("must be a number or an array of numbers (float64); got a {ty}: {e}"),
        )
    })?;
    let view = arr.as_array();
    let mut v = Vec::new();
    v.try_reserve_exact(view.len()).map_err(|_| {
        tg1d_core::Tg1dError::out_of_memory(
            format!("a copy of `{name}`"),
            view.len().saturating_mul(8),
            "give a smaller array or free memory",
        )
    })?;
    v.extend(view.iter().copied());
    Ok(Owned {
        shape: view.shape().to_vec(),
        v,
    })
}

/// `obj` as a NumPy array of bool, integer or float values (masked entries as NaN where
/// `mask` allows them), or an `InputError` naming `name` and the kind of value refused.
fn real_numbers<'py>(obj: &Bound<'py, PyAny>, name: &str, mask: Mask) -> Result<Bound<'py, PyAny>> {
    let np = obj.py().import("numpy")?;
    let ma = np.getattr("ma")?;
    let masked = ma.call_method1("isMaskedArray", (obj,))?.is_truthy()?;
    let data = if masked {
        ma.call_method1("getdata", (obj,))?
    } else {
        obj.clone()
    };
    let arr = np.call_method1("asarray", (data,)).map_err(|e| {
        input_err(
            name,
            format!(
                "must be a number or an array of numbers; got a {} that NumPy cannot read as an array: {e}",
                type_name(obj)
            ),
        )
    })?;
    let dtype = arr.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    let dt = dtype.str()?.to_string();
    let refuse = |what: &str, fix: &str| {
        Err(type_err(
            name,
            format!("must be real numbers; got {what} (dtype {dt}) -- {fix}"),
        ))
    };
    match kind.as_str() {
        "b" | "i" | "u" | "f" => {}
        "c" => {
            return refuse(
                "complex values",
                "pass the real part (x.real) if that is what you mean",
            )
        }
        "M" | "m" => {
            return refuse(
                "dates or durations",
                "give plain numbers in the model's units (seconds: t / np.timedelta64(1, 's'))",
            )
        }
        "U" | "S" => {
            return refuse(
                "text",
                "convert it to numbers first (float(s), np.asarray(x, dtype=float))",
            )
        }
        _ => {
            return refuse(
                "Python objects or records",
                "give an array of numbers (float64)",
            )
        }
    }
    if !masked {
        return Ok(arr);
    }
    let hidden = ma.call_method1("getmaskarray", (obj,))?;
    if !hidden.call_method0("any")?.is_truthy()? {
        return Ok(arr);
    }
    match mask {
        Mask::Refuse => Err(input_err(
            name,
            format!(
                "is a masked array with {} masked entries, and `{name}` has no missing values -- fill them (x.filled(value)) or give a plain array",
                hidden.call_method0("sum")?
            ),
        )),
        Mask::Missing => {
            // a masked datum is not measured: NaN, as the core reads it
            let filled = arr.call_method1("astype", ("float64",))?;
            let out = np.call_method1("where", (hidden, f64::NAN, filled))?;
            Ok(out)
        }
    }
}

/// A 1-D array (a list, a tuple or an ndarray of shape `(n,)`).
pub fn vec1(obj: &Bound<'_, PyAny>, name: &str) -> Result<Vec<f64>> {
    let a = owned(obj, name)?;
    if a.shape.len() != 1 {
        return Err(input_err(
            name,
            format!(
                "must be a 1-D array; got shape {} -- pass a flat sequence of numbers",
                shape_str(&a.shape)
            ),
        ));
    }
    Ok(a.v)
}

/// A scalar (broadcast to `n` values) or an array of shape `(n,)`; `n` is the number of nodes.
pub fn scalar_or_nodes(obj: &Bound<'_, PyAny>, name: &str, n: usize) -> Result<Vec<f64>> {
    let a = owned(obj, name)?;
    match a.shape.len() {
        0 => Ok(vec![a.v[0]; n]),
        1 if a.shape[0] == n => Ok(a.v),
        1 if a.shape[0] == 1 => Ok(vec![a.v[0]; n]),
        _ => Err(input_err(
            name,
            format!(
                "has shape {} but the mesh has {n} nodes -- give a float or an array of shape ({n},)",
                shape_str(&a.shape)
            ),
        )),
    }
}

/// A scalar or an array of shape `(n,)` kept as given (length 1 or `n`), for bounds.
pub fn scalar_or_len(obj: &Bound<'_, PyAny>, name: &str, n: usize) -> Result<Vec<f64>> {
    let a = owned(obj, name)?;
    match a.shape.len() {
        0 => Ok(a.v),
        1 if a.shape[0] == n || a.shape[0] == 1 => Ok(a.v),
        _ => Err(input_err(
            name,
            format!(
                "has shape {}; give a float or an array of shape ({n},)",
                shape_str(&a.shape)
            ),
        )),
    }
}

/// A 2-D array of shape `(rows, cols)` exactly (masked entries as `mask` says).
pub fn grid(
    obj: &Bound<'_, PyAny>,
    name: &str,
    (rows, cols): (usize, usize),
    (rows_name, cols_name): (&str, &str),
    mask: Mask,
) -> Result<Vec<f64>> {
    let a = owned_as(obj, name, mask)?;
    if a.shape != [rows, cols] {
        return Err(input_err(
            name,
            format!(
                "has shape {} but (len({rows_name}), len({cols_name})) = ({rows}, {cols}) -- one row per instant, one column per section",
                shape_str(&a.shape)
            ),
        ));
    }
    Ok(a.v)
}

/// A scalar (kept as one value) or an array of shape `(rows, cols)`, for weights.
pub fn scalar_or_grid(
    obj: &Bound<'_, PyAny>,
    name: &str,
    rows: usize,
    cols: usize,
) -> Result<Vec<f64>> {
    let a = owned(obj, name)?;
    if a.shape.is_empty() {
        return Ok(a.v);
    }
    if a.shape != [rows, cols] {
        return Err(input_err(
            name,
            format!(
                "has shape {}; give a float or an array of shape ({rows}, {cols}) (nt, nz)",
                shape_str(&a.shape)
            ),
        ));
    }
    Ok(a.v)
}

/// A Python number as f64, NaN and infinities rejected.
pub fn finite_f64(obj: &Bound<'_, PyAny>, name: &str) -> Result<f64> {
    let a = owned(obj, name)?;
    if !a.shape.is_empty() && a.v.len() != 1 {
        return Err(input_err(
            name,
            format!(
                "must be a number; got an array of shape {}",
                shape_str(&a.shape)
            ),
        ));
    }
    let x = a.v[0];
    if !x.is_finite() {
        return Err(input_err(name, format!("must be finite (got {x})")));
    }
    Ok(x)
}

/// A number (Python float or int, NumPy scalar, 0-d or one-element array) as f64; anything
/// else is an `InputError` naming the argument. NaN passes: the core's checks name it.
pub fn float(obj: &Bound<'_, PyAny>, name: &str) -> Result<f64> {
    if obj.is_instance_of::<pyo3::types::PyFloat>() || obj.is_instance_of::<pyo3::types::PyInt>() {
        if let Ok(x) = obj.extract::<f64>() {
            return Ok(x);
        }
    }
    let a = owned(obj, name)?;
    if a.v.len() != 1 {
        return Err(input_err(
            name,
            format!(
                "must be a number; got an array of shape {}",
                shape_str(&a.shape)
            ),
        ));
    }
    Ok(a.v[0])
}

/// An optional number: absent or None gives None.
pub fn opt_float(obj: Option<&Bound<'_, PyAny>>, name: &str) -> Result<Option<f64>> {
    match obj {
        None => Ok(None),
        Some(o) if o.is_none() => Ok(None),
        Some(o) => float(o, name).map(Some),
    }
}

/// A number with a default for an absent argument or None.
pub fn float_or(obj: Option<&Bound<'_, PyAny>>, name: &str, default: f64) -> Result<f64> {
    Ok(opt_float(obj, name)?.unwrap_or(default))
}

/// A non-negative integer (Python int or an integral float such as 1e6).
pub fn count(obj: &Bound<'_, PyAny>, name: &str) -> Result<usize> {
    count_from(obj, name, 0)
}

/// An integer the core wants at least `min` of (its constant, e.g. `model::MIN_STEPS`): a
/// negative one is refused here with `min` in the message, the core checks the rest (a
/// count below `min` but not negative gets the core's own message).
pub fn count_from(obj: &Bound<'_, PyAny>, name: &str, min: usize) -> Result<usize> {
    let want = if min == 0 {
        "a non-negative integer".to_string()
    } else {
        format!("an integer >= {min}")
    };
    if obj.is_instance_of::<pyo3::types::PyBool>() {
        return Err(type_err(name, "must be an integer, not a bool"));
    }
    if let Ok(i) = obj.extract::<i64>() {
        return usize::try_from(i)
            .map_err(|_| input_err(name, format!("must be {want} (got {i})")));
    }
    if let Ok(x) = obj.extract::<f64>() {
        if x.is_finite() && x >= 0.0 && x.fract() == 0.0 && x < 9.0e15 {
            return Ok(x as usize);
        }
        return Err(input_err(name, format!("must be {want} (got {x})")));
    }
    Err(type_err(
        name,
        format!("must be {want}; got a {}", type_name(obj)),
    ))
}

/// An optional count (None stays None).
pub fn opt_count(obj: Option<&Bound<'_, PyAny>>, name: &str) -> Result<Option<usize>> {
    match obj {
        None => Ok(None),
        Some(o) if o.is_none() => Ok(None),
        Some(o) => count(o, name).map(Some),
    }
}

/// A 1-D float64 array handed to NumPy without a copy.
pub fn arr1<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArrayDyn<f64>> {
    let n = v.len();
    shaped(py, v, &[n])
}

/// A 0-d float64 array (shape `()`).
pub fn arr0(py: Python<'_>, x: f64) -> Bound<'_, PyArrayDyn<f64>> {
    shaped(py, vec![x], &[])
}

/// A float64 array of the given shape from C-order values (the caller guarantees the length).
pub fn shaped<'py>(py: Python<'py>, v: Vec<f64>, shape: &[usize]) -> Bound<'py, PyArrayDyn<f64>> {
    let n: usize = shape.iter().product();
    let arr: ArrayD<f64> = if v.len() == n {
        match Array::from_shape_vec(IxDyn(shape), v) {
            Ok(a) => a,
            Err(_) => ArrayD::from_elem(IxDyn(shape), f64::NAN),
        }
    } else {
        // a length mismatch is an internal inconsistency: return NaNs of the promised shape
        // rather than panic across the FFI boundary
        ArrayD::from_elem(IxDyn(shape), f64::NAN)
    };
    arr.into_pyarray(py)
}

/// A 2-D float64 array `(rows, cols)` from row-major values.
pub fn arr2(py: Python<'_>, v: Vec<f64>, rows: usize, cols: usize) -> Bound<'_, PyArrayDyn<f64>> {
    shaped(py, v, &[rows, cols])
}

/// An int8 array.
pub fn arr_i8(py: Python<'_>, v: Vec<i8>) -> Bound<'_, PyArrayDyn<i8>> {
    let n = v.len();
    match Array::from_shape_vec(IxDyn(&[n]), v) {
        Ok(a) => a.into_pyarray(py),
        Err(_) => ArrayD::from_elem(IxDyn(&[0]), 0i8).into_pyarray(py),
    }
}

/// The Python type name of `obj` (for messages).
pub fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// A bool (`True`/`False`, or a NumPy bool); anything else is an `InputError` naming the
/// argument (not pyo3's `TypeError`).
pub fn flag(obj: &Bound<'_, PyAny>, name: &str) -> Result<bool> {
    if let Ok(b) = obj.cast::<pyo3::types::PyBool>() {
        return Ok(b.is_true());
    }
    let ty = obj.get_type();
    let numpy_bool = ty
        .module()
        .is_ok_and(|m| m.to_str().is_ok_and(|s| s == "numpy"))
        && matches!(type_name(obj).as_str(), "bool" | "bool_");
    if numpy_bool {
        return Ok(obj.is_truthy()?);
    }
    Err(type_err(
        name,
        format!("must be True or False; got a {}", type_name(obj)),
    ))
}

/// A flag with a default for an absent argument.
pub fn flag_or(obj: Option<&Bound<'_, PyAny>>, name: &str, default: bool) -> Result<bool> {
    obj.map_or(Ok(default), |o| flag(o, name))
}

/// A random seed: an integer in `0..2^64`.
pub fn seed(obj: &Bound<'_, PyAny>, name: &str) -> Result<u64> {
    if obj.is_instance_of::<pyo3::types::PyBool>() || !obj.is_instance_of::<pyo3::types::PyInt>() {
        if type_name(obj).starts_with("int") || type_name(obj).starts_with("uint") {
            // a NumPy integer
            if let Ok(v) = obj.extract::<u64>() {
                return Ok(v);
            }
        }
        return Err(type_err(
            name,
            format!("must be an integer in 0..2**64; got a {}", type_name(obj)),
        ));
    }
    obj.extract::<u64>().map_err(|_| {
        input_err(
            name,
            format!(
                "must be an integer in 0..2**64 (got {})",
                obj.str().map(|s| s.to_string()).unwrap_or_default()
            ),
        )
    })
}

/// A str; anything else is an `InputError` naming the argument.
pub fn text(obj: &Bound<'_, PyAny>, name: &str) -> Result<String> {
    let s = obj
        .cast::<pyo3::types::PyString>()
        .map_err(|_| type_err(name, format!("must be a str; got a {}", type_name(obj))))?;
    Ok(s.to_str()?.to_string())
}

/// NaN-aware equality of float vectors (bitwise on NaN).
pub fn same(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()))
}
