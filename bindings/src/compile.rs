//! Compiler binding: `compile_plan`.
use guidefetch_core::compile;
use pyo3::prelude::*;

use crate::errors::IntoPyResult;

/// Normalized plan JSON → `{"actions": [{id, step, robot, skill, target, params, deps}], "levels"}`.
/// Raises `PlanParseError` for a malformed plan, `PlanValidationError` for a wrong level shape.
#[pyfunction]
fn compile_plan(py: Python<'_>, normalized_plan_json: &str, schedule: &str) -> PyResult<String> {
    compile::compile_plan_json(normalized_plan_json, schedule).py_err(py)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(compile_plan, m)?)?;
    Ok(())
}
