//! The one typed error of the core. Every variant says what was expected, what was found, and where.
use serde::{Deserialize, Serialize};

/// One broken rule: a stable id (e.g. `capability.skill`) and a readable message.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Violation {
    pub rule: String,
    pub message: String,
}

impl Violation {
    pub fn new(rule: impl Into<String>, message: impl Into<String>) -> Self {
        Self { rule: rule.into(), message: message.into() }
    }
}

#[derive(Debug, Clone, thiserror::Error)]
pub enum Error {
    /// The raw text is not exactly one well-formed plan object (rule ids `parse.*`, `schema.*`).
    #[error("{}", .0.message)]
    Parse(Violation),
    /// The plan parsed but breaks one or more rules; all of them are listed.
    #[error("plan rejected: {}", .0.iter().map(|v| format!("[{}] {}", v.rule, v.message)).collect::<Vec<_>>().join("; "))]
    Validation(Vec<Violation>),
    /// Unknown scene or malformed registry data.
    #[error("registry: {0}")]
    Registry(String),
    /// Invalid configuration value.
    #[error("config: {0}")]
    Config(String),
    /// Array shape or dtype mismatch at the batch boundary.
    #[error("shape: {0}")]
    Shape(String),
    /// Record (de)serialization or schema-version problem.
    #[error("record: {0}")]
    Record(String),
}

impl Error {
    /// All violations carried by this error, as `(rule, message)` records.
    pub fn violations(&self) -> Vec<Violation> {
        match self {
            Error::Parse(v) => vec![v.clone()],
            Error::Validation(vs) => vs.clone(),
            Error::Registry(m) => vec![Violation::new("registry", m.clone())],
            Error::Config(m) => vec![Violation::new("config", m.clone())],
            Error::Shape(m) => vec![Violation::new("shape", m.clone())],
            Error::Record(m) => vec![Violation::new("record", m.clone())],
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Return early with an error: `bail!(Error::Config(format!(...)))`.
#[macro_export]
macro_rules! bail {
    ($e:expr) => {
        return Err($e.into())
    };
}

/// Return early with an error unless the condition holds.
#[macro_export]
macro_rules! ensure {
    ($cond:expr, $e:expr) => {
        if !($cond) {
            return Err($e.into());
        }
    };
}
