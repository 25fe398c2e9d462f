//! Map each core error variant to its own Python exception (defined in `guidefetch.errors`,
//! all under `GuideFetchError`; parse and validation errors subclass `ValueError`).
use guidefetch_core::Error;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// Convert a core error into the matching Python exception, carrying `.violations`
/// (a list of `{"rule", "message"}` dicts).
pub fn to_py(py: Python<'_>, err: Error) -> PyErr {
    let name = match &err {
        Error::Parse(_) => "PlanParseError",
        Error::Validation(_) => "PlanValidationError",
        Error::Registry(_) => "RegistryError",
        Error::Config(_) => "ConfigError",
        Error::Shape(_) => "ShapeError",
        Error::Record(_) => "RecordError",
    };
    let build = || -> PyResult<PyErr> {
        let module = py.import("guidefetch.errors")?;
        let cls = module.getattr(name)?;
        let list = PyList::empty(py);
        for v in err.violations() {
            let d = PyDict::new(py);
            d.set_item("rule", &v.rule)?;
            d.set_item("message", &v.message)?;
            list.append(d)?;
        }
        let exc = cls.call1((err.to_string(), list))?;
        Ok(PyErr::from_value(exc))
    };
    build().unwrap_or_else(|e| e)
}

/// Extension trait: `core_result.py_err(py)?`.
pub trait IntoPyResult<T> {
    fn py_err(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for Result<T, Error> {
    fn py_err(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| to_py(py, e))
    }
}
