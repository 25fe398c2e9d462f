//! The exception classes of guidefetch, created here once per interpreter (at module init) and
//! added to `_core`; `guidefetch.errors` re-exports them. Each core error variant raises its own
//! class, all under `GuideFetchError`, with `.violations` (a list of `{"rule", "message"}` dicts).
//!
//! A raise reads the classes from a [`GILOnceCell`]: no import and no attribute lookup.
//!
//! The classes are made by calling `type(name, bases, dict)`, as `PyErr_NewExceptionWithDoc` does
//! internally, because most of them have two bases (e.g. `PlanParseError(GuideFetchError,
//! ValueError)`) and `GuideFetchError` has its own `__init__` and `rules`, which
//! `create_exception!` cannot give (and the workspace denies `unsafe` for the raw C call).
//! `__module__` is `guidefetch.errors`, so tracebacks and pickles name the classes as before.
use guidefetch_core::Error;
use pyo3::exceptions::{PyException, PyKeyError, PyRuntimeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::sync::GILOnceCell;
use pyo3::types::{PyDict, PyList, PyTuple, PyType};
use pyo3::PyTypeInfo;

/// Which builtin exception a class derives from besides `GuideFetchError`.
#[derive(Clone, Copy)]
enum Also {
    Nothing,
    ValueError,
    KeyError,
    RuntimeError,
}

/// Name, second base and docstring of each subclass of `GuideFetchError`, in [`Kind`] order.
const SUBCLASSES: [(&str, Also, &str); 8] = [
    ("PlanParseError", Also::ValueError, "Raw text is not exactly one well-formed plan object (rules ``parse.*``, ``schema.*``)."),
    ("PlanValidationError", Also::ValueError, "The plan parsed but violates registry, capability or schedule rules."),
    ("RegistryError", Also::KeyError, "Unknown scene or malformed registry data."),
    ("ConfigError", Also::ValueError, "Invalid configuration value."),
    ("ShapeError", Also::ValueError, "Array shape or dtype mismatch at the batch boundary."),
    ("RecordError", Also::Nothing, "Run-record (de)serialization or schema-version problem."),
    ("BackendUnavailable", Also::RuntimeError, "A simulation backend (e.g. warp without a GPU) cannot run here."),
    (
        "BackendError",
        Also::RuntimeError,
        "A simulation backend hit a condition that makes its physics wrong (e.g. a buffer overflow).",
    ),
];

const BASE_DOC: &str = "Base class of every error raised by guidefetch.\n\n\
    ``GuideFetchError(message, violations=None)``: ``violations`` is a list of\n\
    ``{\"rule\": ..., \"message\": ...}`` dicts (the records the CLI prints); ``rules`` lists their rule ids.";

/// Index of a class in [`Classes::all`] (0 is `GuideFetchError`, then [`SUBCLASSES`] order).
#[derive(Clone, Copy)]
enum Kind {
    PlanParse = 1,
    PlanValidation = 2,
    Registry = 3,
    Config = 4,
    Shape = 5,
    Record = 6,
}

struct Classes {
    /// `GuideFetchError`, then the [`SUBCLASSES`].
    all: Vec<Py<PyType>>,
}

static CLASSES: GILOnceCell<Classes> = GILOnceCell::new();

/// `GuideFetchError.__init__`: a Rust function bound to instances like a Python method (a builtin
/// function stored in a class dict does not bind to the instance; this descriptor binds it with
/// `types.MethodType`, looked up once when the classes are made).
#[pyclass(frozen, module = "guidefetch._core", name = "_InstanceMethod")]
struct InstanceMethod {
    func: PyObject,
    method_type: PyObject,
}

#[pymethods]
impl InstanceMethod {
    fn __get__(&self, py: Python<'_>, obj: Option<PyObject>, _owner: Option<PyObject>) -> PyResult<PyObject> {
        match obj {
            Some(obj) => self.method_type.call1(py, (self.func.clone_ref(py), obj)),
            None => Ok(self.func.clone_ref(py)),
        }
    }
}

/// `GuideFetchError(message, violations=None)`: `args == (message,)`, `violations` a new list.
#[pyfunction]
#[pyo3(name = "__init__", signature = (slf, /, message, violations = None))]
fn exception_init(slf: &Bound<'_, PyAny>, message: &Bound<'_, PyAny>, violations: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
    let py = slf.py();
    slf.setattr(intern!(py, "args"), PyTuple::new(py, [message])?)?;
    let list = match violations {
        Some(v) if v.is_truthy()? => PyList::new(py, v.try_iter()?.collect::<PyResult<Vec<_>>>()?)?,
        _ => PyList::empty(py),
    };
    slf.setattr(intern!(py, "violations"), list)
}

/// `GuideFetchError.rules`: the rule id of each violation, in order.
#[pyfunction]
#[pyo3(name = "rules")]
fn exception_rules<'py>(slf: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyList>> {
    let py = slf.py();
    let rules = slf
        .getattr(intern!(py, "violations"))?
        .try_iter()?
        .map(|v| v?.get_item(intern!(py, "rule")))
        .collect::<PyResult<Vec<_>>>()?;
    PyList::new(py, rules)
}

fn new_class<'py>(py: Python<'py>, name: &str, bases: Bound<'py, PyTuple>, dict: Bound<'py, PyDict>, doc: &str) -> PyResult<Py<PyType>> {
    dict.set_item("__module__", "guidefetch.errors")?;
    dict.set_item("__doc__", doc)?;
    let cls = PyType::type_object(py).call1((name, bases, dict))?;
    Ok(cls.downcast_into::<PyType>()?.unbind())
}

fn create(py: Python<'_>) -> PyResult<Classes> {
    let builtins = py.import("builtins")?;
    let dict = PyDict::new(py);
    let init = InstanceMethod {
        func: wrap_pyfunction!(exception_init, py)?.into_any().unbind(),
        method_type: py.import("types")?.getattr("MethodType")?.unbind(),
    };
    dict.set_item("__init__", Bound::new(py, init)?)?;
    let rules_doc = "Rule ids of ``violations``, in order.";
    let rules = builtins.getattr("property")?.call1((wrap_pyfunction!(exception_rules, py)?, py.None(), py.None(), rules_doc))?;
    dict.set_item("rules", rules)?;
    let base = new_class(py, "GuideFetchError", PyTuple::new(py, [PyException::type_object(py)])?, dict, BASE_DOC)?;
    let mut all = Vec::with_capacity(1 + SUBCLASSES.len());
    all.push(base.clone_ref(py));
    for (name, also, doc) in SUBCLASSES {
        let base = base.bind(py).clone();
        let bases = match also {
            Also::Nothing => PyTuple::new(py, [base])?,
            Also::ValueError => PyTuple::new(py, [base, PyValueError::type_object(py)])?,
            Also::KeyError => PyTuple::new(py, [base, PyKeyError::type_object(py)])?,
            Also::RuntimeError => PyTuple::new(py, [base, PyRuntimeError::type_object(py)])?,
        };
        let dict = PyDict::new(py);
        if matches!(also, Also::KeyError) {
            // KeyError would repr() the message
            dict.set_item("__str__", PyException::type_object(py).getattr("__str__")?)?;
        }
        all.push(new_class(py, name, bases, dict, doc)?);
    }
    Ok(Classes { all })
}

fn classes(py: Python<'_>) -> PyResult<&Classes> {
    CLASSES.get_or_try_init(py, || create(py))
}

/// Make the classes (once) and add them to `_core`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    for cls in &classes(m.py())?.all {
        let cls = cls.bind(m.py());
        m.add(cls.name()?, cls)?;
    }
    Ok(())
}

/// Convert a core error into the matching Python exception, carrying `.violations`
/// (a list of `{"rule", "message"}` dicts).
pub fn to_py(py: Python<'_>, err: Error) -> PyErr {
    let kind = match &err {
        Error::Parse(_) => Kind::PlanParse,
        Error::Validation(_) => Kind::PlanValidation,
        Error::Registry(_) => Kind::Registry,
        Error::Config(_) => Kind::Config,
        Error::Shape(_) => Kind::Shape,
        Error::Record(_) => Kind::Record,
    };
    let build = || -> PyResult<PyErr> {
        let cls = classes(py)?.all[kind as usize].bind(py);
        let list = PyList::empty(py);
        for v in err.violations() {
            let d = PyDict::new(py);
            d.set_item(intern!(py, "rule"), &v.rule)?;
            d.set_item(intern!(py, "message"), &v.message)?;
            list.append(d)?;
        }
        Ok(PyErr::from_value(cls.call1((err.to_string(), list))?))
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
