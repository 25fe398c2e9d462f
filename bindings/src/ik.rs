//! IK binding: `ik_dls_step(jac, err, damping)` over numpy arrays.
use guidefetch_core::{ik, Error};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::{to_py, IntoPyResult};
use crate::execute::{describe, readonly3};

/// Damped least squares step per world: `dq = Jᵀ (J Jᵀ + damping² I)⁻¹ err`.
/// `jac (nworld, m, nv)`, `err (nworld, m)` float64 with m = 6 or 3; returns `dq (nworld, nv)`.
#[pyfunction]
fn ik_dls_step<'py>(
    py: Python<'py>,
    jac: &Bound<'py, PyAny>,
    err: &Bound<'py, PyAny>,
    damping: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let j = readonly3(py, jac, "jac", "(nworld, 6 or 3, nv)")?;
    let [nworld, m, nv] = [j.shape()[0], j.shape()[1], j.shape()[2]];
    let e_arr = err.downcast::<PyArray2<f64>>().map_err(|_| {
        to_py(py, Error::Shape(format!("err: expected a float64 array of shape ({nworld}, {m}), found {}", describe(err))))
    })?;
    let e = e_arr.try_readonly().map_err(|x| to_py(py, Error::Shape(format!("err: cannot borrow array: {x}"))))?;
    if e.shape() != [nworld, m] || !e.is_c_contiguous() {
        return Err(to_py(
            py,
            Error::Shape(format!("err: expected a C-contiguous array of shape ({nworld}, {m}), found shape {:?}", e.shape())),
        ));
    }
    let js = j.as_slice().map_err(|x| to_py(py, Error::Shape(format!("jac: {x}"))))?;
    let es = e.as_slice().map_err(|x| to_py(py, Error::Shape(format!("err: {x}"))))?;
    let dq = ik::dls_step(js, es, nworld, m, nv, damping).py_err(py)?;
    PyArray1::from_vec(py, dq).reshape([nworld, nv])
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(ik_dls_step, m)?)?;
    Ok(())
}
