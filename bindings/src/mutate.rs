//! Mutation-test binding: `mutation_test`.
use guidefetch_core::mutate;
use pyo3::prelude::*;

use crate::errors::IntoPyResult;

/// `{"controls": [...], "mutants": [...], "summary": {...}}` of the 32-mutant validator test.
#[pyfunction]
fn mutation_test(py: Python<'_>) -> PyResult<String> {
    mutate::mutation_test_json().py_err(py)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(mutation_test, m)?)?;
    Ok(())
}
