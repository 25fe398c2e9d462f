//! Conversions between core types and Python objects, in one place.
//! JSON crosses the boundary as `str` (serde_json on the Rust side, `json` on the Python side);
//! arrays cross as numpy views (rust-numpy), never as Python lists in hot paths.
use pyo3::prelude::*;

/// Serialize a value to a JSON string, mapping failures to `RecordError`.
pub fn to_json<T: serde::Serialize>(py: Python<'_>, value: &T) -> PyResult<String> {
    serde_json::to_string(value)
        .map_err(|e| crate::errors::to_py(py, guidefetch_core::Error::Record(e.to_string())))
}
