//! Validation bindings: `validate_plan`, `validate_plan_bytes`.
use guidefetch_core::plan::Schedule;
use guidefetch_core::registry::Registry;
use guidefetch_core::validate;
use pyo3::prelude::*;

use crate::convert::to_json;
use crate::errors::IntoPyResult;

fn schedule_of(py: Python<'_>, s: &str) -> PyResult<Schedule> {
    s.parse::<Schedule>().py_err(py)
}

/// `{"accepted", "plan", "errors", "notes", "levels"}`; never raises for a bad plan
/// (only `RegistryError` / `ConfigError` for an unknown scene or schedule).
#[pyfunction]
fn validate_plan(py: Python<'_>, text: &str, scene: &str, schedule: &str) -> PyResult<String> {
    let reg = Registry::get(scene).py_err(py)?;
    let out = validate::check_text(text, reg, schedule_of(py, schedule)?);
    to_json(py, &out)
}

/// `validate_plan` over raw bytes (invalid UTF-8 → rejected with `parse.encoding`).
#[pyfunction]
fn validate_plan_bytes(py: Python<'_>, data: &[u8], scene: &str, schedule: &str) -> PyResult<String> {
    let reg = Registry::get(scene).py_err(py)?;
    let out = validate::check_bytes(data, reg, schedule_of(py, schedule)?);
    to_json(py, &out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(validate_plan, m)?)?;
    m.add_function(wrap_pyfunction!(validate_plan_bytes, m)?)?;
    Ok(())
}
