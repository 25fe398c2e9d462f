//! Executor binding: `Executor`, `gate_config_json`, and the snapshot/route/mode/skill/gate
//! constants.
//! Snapshots arrive as zero-copy numpy views; commands leave as fresh numpy arrays.
use guidefetch_core::config::{self, GateConfig};
use guidefetch_core::execute::{self, Commands, WorldSpec, MODES, NFIELD, NROBOT, NROUTE, ROUTES, SKILLS, SNAPSHOT_FIELDS};
use guidefetch_core::gates::Gate;
use guidefetch_core::Error;
use numpy::{PyArray1, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::errors::{to_py, IntoPyResult};

/// Borrow a C-contiguous float64 3-D array, or raise `ShapeError` naming what was expected.
pub(crate) fn readonly3<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, what: &str, expected: &str) -> PyResult<PyReadonlyArray3<'py, f64>> {
    let arr = obj.downcast::<PyArray3<f64>>().map_err(|_| {
        let found = describe(obj);
        to_py(py, Error::Shape(format!("{what}: expected a float64 array of shape {expected}, found {found}")))
    })?;
    let ro = arr.try_readonly().map_err(|e| to_py(py, Error::Shape(format!("{what}: cannot borrow array: {e}"))))?;
    if !ro.is_c_contiguous() {
        return Err(to_py(py, Error::Shape(format!("{what}: expected a C-contiguous array, found a strided view (use np.ascontiguousarray)"))));
    }
    Ok(ro)
}

/// `"float32 array of shape (4, 4, 23)"` or the Python type name.
pub(crate) fn describe(obj: &Bound<'_, PyAny>) -> String {
    let dtype = obj.getattr("dtype").and_then(|d| d.str()).map(|s| s.to_string());
    let shape = obj.getattr("shape").and_then(|s| s.str()).map(|s| s.to_string());
    match (dtype, shape) {
        (Ok(d), Ok(s)) => format!("{d} array of shape {s}"),
        _ => obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "an unknown object".into()),
    }
}

/// Batched schedule executor over `nworld` worlds (see docs/ARCHITECTURE.md, "Executor contract").
#[pyclass(name = "Executor", module = "guidefetch._core")]
pub struct PyExecutor {
    pub(crate) inner: execute::Executor,
}

fn commands_dict<'py>(py: Python<'py>, c: &Commands, nworld: usize) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mode", PyArray1::from_slice(py, &c.mode).reshape([nworld, NROBOT])?)?;
    d.set_item("route", PyArray1::from_slice(py, &c.route).reshape([nworld, NROBOT])?)?;
    d.set_item("mode_elapsed_s", PyArray1::from_slice(py, &c.mode_elapsed_s).reshape([nworld, NROBOT])?)?;
    d.set_item("active", PyArray1::from_slice(py, &c.active))?;
    d.set_item("sync_object", PyArray1::from_slice(py, &c.sync_object))?;
    Ok(d)
}

#[pymethods]
impl PyExecutor {
    #[new]
    #[pyo3(signature = (plans_json, schedules, pickup_ids, final_ids, object_ids, config_json, route_end_xy, dt_s))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        plans_json: Vec<String>,
        schedules: Vec<String>,
        pickup_ids: Vec<String>,
        final_ids: Vec<String>,
        object_ids: Vec<String>,
        config_json: &str,
        route_end_xy: &Bound<'_, PyAny>,
        dt_s: f64,
    ) -> PyResult<Self> {
        let n = plans_json.len();
        for (name, len) in [
            ("schedules", schedules.len()),
            ("pickup_ids", pickup_ids.len()),
            ("final_ids", final_ids.len()),
            ("object_ids", object_ids.len()),
        ] {
            if len != n {
                return Err(to_py(
                    py,
                    Error::Shape(format!("{name}: expected one entry per world ({n}, as plans_json), found {len}")),
                ));
            }
        }
        let cfg = GateConfig::from_json(config_json).py_err(py)?;
        let ends = readonly3(py, route_end_xy, "route_end_xy", &format!("({n}, {NROUTE}, 2)"))?;
        let shape = ends.shape();
        if shape != [n, NROUTE, 2] {
            return Err(to_py(
                py,
                Error::Shape(format!("route_end_xy: expected shape ({n}, {NROUTE}, 2), found {shape:?}")),
            ));
        }
        let specs: Vec<WorldSpec<'_>> = (0..n)
            .map(|w| WorldSpec {
                plan_json: &plans_json[w],
                schedule: &schedules[w],
                pickup_id: &pickup_ids[w],
                final_id: &final_ids[w],
                object_id: &object_ids[w],
            })
            .collect();
        let slice = ends.as_slice().map_err(|e| to_py(py, Error::Shape(format!("route_end_xy: {e}"))))?;
        let inner = execute::Executor::new(&specs, cfg, slice, dt_s).py_err(py)?;
        Ok(Self { inner })
    }

    /// Advance over one snapshot `(nworld, nsub, NFIELD)` float64 (C-contiguous, read in place);
    /// returns the commands dict for the next tick.
    ///
    /// `advance` (optional, bool `(nworld,)`): step only these worlds; the others keep their
    /// clock and commands and their rows are not read (event stepping).
    #[pyo3(signature = (snapshot, advance=None))]
    fn step<'py>(&mut self, py: Python<'py>, snapshot: &Bound<'py, PyAny>, advance: Option<PyReadonlyArray1<'py, bool>>) -> PyResult<Bound<'py, PyDict>> {
        let nworld = self.inner.nworld();
        let ro = readonly3(py, snapshot, "snapshot", &format!("({nworld}, nsub, {NFIELD})"))?;
        let s = ro.shape();
        let shape = [s[0], s[1], s[2]];
        let data = ro.as_slice().map_err(|e| to_py(py, Error::Shape(format!("snapshot: {e}"))))?;
        let adv = match &advance {
            Some(a) => Some(a.as_slice().map_err(|e| to_py(py, Error::Shape(format!("advance: {e}"))))?),
            None => None,
        };
        let inner = &mut self.inner;
        py.allow_threads(|| inner.step_worlds(data, shape, adv).map(|_| ())).py_err(py)?;
        commands_dict(py, self.inner.commands(), nworld)
    }

    /// The current commands (before the first `step`: the initial IDLE/PARKED modes).
    fn commands<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        commands_dict(py, self.inner.commands(), self.inner.nworld())
    }

    /// True when no world is active.
    fn done(&self) -> bool {
        self.inner.done()
    }

    /// One JSON result per world (actions, terminal booleans, gates, makespan, lift, paths).
    fn results_json(&self) -> Vec<String> {
        self.inner.results_json()
    }

    /// The same results as dicts, converted from the core's typed results (no JSON text); with
    /// `worlds`, only those worlds', in that order.
    #[pyo3(signature = (worlds=None))]
    fn results(&self, py: Python<'_>, worlds: Option<Vec<usize>>) -> PyResult<Vec<PyObject>> {
        let results = match worlds {
            None => self.inner.results(),
            Some(ws) => self.inner.results_of(&ws).ok_or_else(|| {
                pyo3::exceptions::PyIndexError::new_err(format!(
                    "results: world indices must be below nworld = {}, found {ws:?}",
                    self.inner.nworld()
                ))
            })?,
        };
        results
            .iter()
            .map(|r| match pythonize::pythonize(py, r) {
                Ok(obj) => Ok(obj.unbind()),
                Err(e) => Err(pyo3::exceptions::PyRuntimeError::new_err(format!("cannot convert a world result: {e}"))),
            })
            .collect()
    }

    /// Repairs allowed per episode (`--replan K`); 0 (the default): a failed gate ends the episode.
    #[getter]
    fn get_replan(&self) -> Vec<u32> {
        self.inner.replan().to_vec()
    }

    /// An int (every world) or one count per world.
    #[setter]
    fn set_replan(&mut self, py: Python<'_>, k: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.inner.nworld();
        let ks: Vec<u32> = match k.extract::<u32>() {
            Ok(x) => vec![x; n],
            Err(_) => k.extract::<Vec<u32>>().map_err(|_| {
                pyo3::exceptions::PyTypeError::new_err(format!("replan: expected an integer >= 0 or {n} of them, found {}", describe(k)))
            })?,
        };
        self.inner.set_replan(&ks).py_err(py)
    }

    /// The feedback events of the worlds waiting for a repair, as dicts (world, time_s, attempt,
    /// failed actions with their gate readings, the plan's actions and states, robot and object
    /// poses); empty when none waits.
    fn feedback(&self, py: Python<'_>) -> PyResult<Vec<PyObject>> {
        self.inner
            .feedback()
            .into_iter()
            .map(|f| match pythonize::pythonize(py, f) {
                Ok(obj) => Ok(obj.unbind()),
                Err(e) => Err(pyo3::exceptions::PyRuntimeError::new_err(format!("cannot convert a feedback event: {e}"))),
            })
            .collect()
    }

    /// Resume waiting world `world` with a compiled effective plan (`validate_repair(...)["compiled"]`
    /// as JSON), or give up with `None` (the world ends, failed). Raises `PlanValidationError`
    /// (rules `execute.*`) for a plan the loader rejects, leaving the world waiting.
    #[pyo3(signature = (world, plan_json=None))]
    fn apply_repair(&mut self, py: Python<'_>, world: usize, plan_json: Option<&str>) -> PyResult<()> {
        self.inner.apply_repair(world, plan_json).py_err(py)
    }

    /// The validated gate config in force, as JSON.
    fn config_json(&self) -> String {
        self.inner.config().to_json()
    }

    #[getter]
    fn nworld(&self) -> usize {
        self.inner.nworld()
    }

    #[getter]
    fn dt_s(&self) -> f64 {
        self.inner.dt_s()
    }

    fn __repr__(&self) -> String {
        format!("Executor(nworld={}, dt_s={}, done={})", self.inner.nworld(), self.inner.dt_s(), self.inner.done())
    }
}

/// Default gate thresholds, phase durations and timeouts as JSON (units in the names).
#[pyfunction]
fn gate_config_json() -> String {
    config::gate_config_json()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<PyExecutor>()?;
    m.add_function(wrap_pyfunction!(gate_config_json, m)?)?;
    m.add("SNAPSHOT_FIELDS", SNAPSHOT_FIELDS.to_vec())?;
    m.add("NFIELD", NFIELD)?;
    m.add("ROUTES", ROUTES.to_vec())?;
    m.add("NROUTE", NROUTE)?;
    m.add("ROBOTS", execute::ROBOTS.to_vec())?;
    let modes = PyDict::new(py);
    for (code, name) in MODES.iter().enumerate() {
        modes.set_item(*name, code as i32)?;
    }
    m.add("MODES", modes)?;
    m.add("SKILLS", PyTuple::new(py, SKILLS)?)?;
    m.add("GATES", PyTuple::new(py, Gate::ALL.map(Gate::id))?)?;
    Ok(())
}
