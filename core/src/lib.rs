//! GuideFetch core (pure Rust, no Python).
//!
//! Data flows one way: plan → validate → compile → execute (gates, state machines) → record.
//! Each module owns one concern:
//! - [`registry`]: scenes, robots and capability sets, stations, object, aliases, geometry.
//! - [`plan`]: action records, JSON extraction from raw model text, alias normalization.
//! - [`validate`]: the rules of paper §4.1, every violation with a stable rule id.
//! - [`mutate`]: the 32 single-edit mutants of paper §5.2 and their kill matrix.
//! - [`repair`]: repair answers (`--replan K`) checked against the mission state and compiled.
//! - [`compile`]: validated plan → DAG with stable action ids and nominal levels.
//! - [`config`]: every gate threshold and timeout, units in the names.
//! - [`gates`]: terminal predicates evaluated over struct-of-arrays snapshots.
//! - [`execute`]: batched branch state machines over `nworld` worlds.
//! - [`ik`]: batched damped-least-squares IK steps (nalgebra).
//! - [`transport`]: kinematic root transport along the registered routes, all worlds at once.
//! - [`kinematic`]: a world's ticks outside its manipulation window, run to its next event.
//! - [`record`]: run-record types of paper §4.4 (serde, schema version).
//! - [`scene_file`]: the scene-file format (registry file, layout file) and its checks up to geometry.
pub mod error;
pub mod registry;
pub mod plan;
pub mod validate;
pub mod mutate;
pub mod compile;
pub mod repair;
pub mod config;
pub mod gates;
pub mod execute;
pub mod ik;
pub mod transport;
pub mod kinematic;
pub mod record;
pub mod scene_file;

pub use error::{Error, Result, Violation};
