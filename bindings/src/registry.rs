//! Registry bindings: `registry_json`, `scenes`, `register_scene`, `registered_scenes`,
//! `scripted_plan_json`.
use guidefetch_core::{plan, registry};
use pyo3::prelude::*;

use crate::errors::IntoPyResult;

/// Full registry of a scene as JSON (robots, stations, object, skills, geometry).
#[pyfunction]
fn registry_json(py: Python<'_>, scene: &str) -> PyResult<String> {
    registry::registry_json(scene).py_err(py)
}

/// Scene names in canonical order.
#[pyfunction]
fn scenes() -> Vec<String> {
    registry::SCENES.iter().map(|s| s.to_string()).collect()
}

/// Register a scene from its full registry JSON (geometry included); returns its name.
#[pyfunction]
fn register_scene(py: Python<'_>, registry_json: &str) -> PyResult<String> {
    registry::register_scene(registry_json).py_err(py)
}

/// Names of the scenes registered at run time, in registration order.
#[pyfunction]
fn registered_scenes() -> Vec<String> {
    registry::Registry::registered()
}

/// The scripted reference plan (plan format) of a scene and schedule.
#[pyfunction]
fn scripted_plan_json(py: Python<'_>, scene: &str, schedule: &str) -> PyResult<String> {
    plan::scripted_plan_json(scene, schedule).py_err(py)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(registry_json, m)?)?;
    m.add_function(wrap_pyfunction!(scenes, m)?)?;
    m.add_function(wrap_pyfunction!(register_scene, m)?)?;
    m.add_function(wrap_pyfunction!(registered_scenes, m)?)?;
    m.add_function(wrap_pyfunction!(scripted_plan_json, m)?)?;
    Ok(())
}
