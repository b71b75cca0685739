//! Saving and restoring: JSON states and the restore function pickles refer to. A restored
//! state is validated by the core's deserialization (its types are valid by construction).

use crate::errors::{input_err, Result};
use crate::network::PyNetwork;
use crate::problem::{ProblemKind, PyProblem};
use crate::vessel::PyVessel;
use pyo3::prelude::*;
use tg1d_core::model::Problem;
use tg1d_core::network::{NetProblem, Network};

/// A saved state that does not read back: the core's own error when its validation refused a
/// value (its name and class), else an input error naming `what`.
pub(crate) fn json_err(what: &str, e: serde_json::Error) -> crate::errors::Error {
    // (only the refusal behind this error: one kept from an earlier, recovered read is dropped)
    if let Some(core) = tg1d_core::error::take_refused() {
        if e.to_string().contains(&core.to_string()) {
            return core.into();
        }
    }
    input_err(
        what,
        format!("cannot read the saved state: {e} -- it was written by another version of tg1d?"),
    )
}

/// The restore function pickles refer to.
pub(crate) fn restorer(py: Python<'_>) -> Result<Bound<'_, PyAny>> {
    Ok(py.import("tg1d._tg1d")?.getattr("_from_json")?)
}

pub(crate) fn problem_json(p: &PyProblem) -> Result<String> {
    let v = match &p.kind {
        ProblemKind::Single(inner) => {
            serde_json::json!({ "problem": inner, "memory_budget": p.memory_budget })
        }
        ProblemKind::Network(inner) => {
            serde_json::json!({ "network_problem": inner, "memory_budget": p.memory_budget })
        }
    };
    serde_json::to_string(&v).map_err(|e| json_err("Problem", e))
}

pub(crate) fn problem_from_json(s: &str) -> Result<PyProblem> {
    let mut v: serde_json::Value = serde_json::from_str(s).map_err(|e| json_err("Problem", e))?;
    // absent or null: no budget given; anything but a count of bytes is refused (it was
    // dropped silently)
    let budget = match v.get("memory_budget") {
        None | Some(serde_json::Value::Null) => None,
        Some(serde_json::Value::Number(n)) if n.as_u64().is_some() => {
            Some(usize::try_from(n.as_u64().unwrap_or(0)).map_err(|_| {
                input_err("memory_budget", format!("{n} bytes does not fit this platform"))
            })?)
        }
        Some(other) => {
            return Err(input_err(
                "memory_budget",
                format!("the saved value {other} is no count of bytes -- give a non-negative integer or null"),
            ))
        }
    };
    if let Some(np) = v.get_mut("network_problem").map(serde_json::Value::take) {
        // (deserialization validates: the core's types are valid by construction)
        let np: NetProblem = serde_json::from_value(np).map_err(|e| json_err("Problem", e))?;
        return Ok(PyProblem {
            kind: ProblemKind::Network(np),
            memory_budget: budget,
        });
    }
    let p = v
        .get_mut("problem")
        .map(serde_json::Value::take)
        .unwrap_or(serde_json::Value::Null);
    let inner: Problem = serde_json::from_value(p).map_err(|e| json_err("Problem", e))?;
    Ok(PyProblem {
        kind: ProblemKind::Single(inner),
        memory_budget: budget,
    })
}

/// Restore a pickled object (`kind` is "Vessel" or "Problem").
#[pyfunction]
pub fn _from_json(py: Python<'_>, kind: &str, state: &str) -> Result<Py<PyAny>> {
    match kind {
        "Vessel" => Ok(Py::new(py, PyVessel::from_json(state)?)?.into_any()),
        "Problem" => Ok(Py::new(py, problem_from_json(state)?)?.into_any()),
        "Network" => {
            let n: Network = serde_json::from_str(state).map_err(|e| json_err("Network", e))?;
            Ok(Py::new(py, PyNetwork { inner: n })?.into_any())
        }
        _ => Err(input_err("kind", format!("unknown saved kind {kind:?}"))),
    }
}
