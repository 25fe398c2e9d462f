//! Run-record binding: `check_record`.
use guidefetch_core::record;
use pyo3::prelude::*;

use crate::errors::IntoPyResult;

/// Validate one run record against the schema; returns its canonical JSON, raises `RecordError`.
#[pyfunction]
fn check_record(py: Python<'_>, record_json: &str) -> PyResult<String> {
    record::check_record(record_json).py_err(py)
}

/// The record schema version this build reads and writes.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(check_record, m)?)?;
    m.add("RECORD_SCHEMA_VERSION", record::SCHEMA_VERSION)?;
    Ok(())
}
