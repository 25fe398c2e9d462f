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

/// A repair answer checked against the mission state (`guidefetch_core::repair`): `text` the
/// planner's answer, `current_compiled_json` the world's current compiled plan, `feedback_json` the
/// executor's feedback event. Returns JSON `{decision, accepted, errors, plan, effective, compiled, notes}`.
#[pyfunction]
fn validate_repair(py: Python<'_>, text: &str, current_compiled_json: &str, feedback_json: &str, scene: &str, schedule: &str) -> PyResult<String> {
    guidefetch_core::repair::validate_repair_json(text, current_compiled_json, feedback_json, scene, schedule).py_err(py)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(compile_plan, m)?)?;
    m.add_function(wrap_pyfunction!(validate_repair, m)?)?;
    Ok(())
}
