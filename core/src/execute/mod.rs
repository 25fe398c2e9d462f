//! Batched schedule execution (paper §3 Eq. 2, §4.2, §4.4): branch state machines for `nworld`
//! worlds, driven by struct-of-arrays snapshots of every physics substep.
//!
//! Per world the executor holds the compiled actions (states pending / running / succeeded /
//! failed), per-robot state (station, running action, mode, mode start time) and the grasp
//! measurements. `step` reads one snapshot `(nworld, nsub, NFIELD)` (row-major `f64`), evaluates the
//! running actions' terminal predicates at every substep, timestamps events with that substep's
//! `time_s`, releases successors at the same substep, propagates failures, and returns per-world
//! commands for the next control tick.
//!
//! Timing rules (documented in docs/ARCHITECTURE.md, "Executor contract"):
//! - The first `step` call starts every action without dependencies at its first substep (call it
//!   with the post-stabilization state, `nsub = 1`, `time_s = 0`, to get the first commands).
//! - A transition at substep k is timestamped with `time_s[k]`, but the simulation only runs the new
//!   mode from the next snapshot on. A robot's predicates, phase-frame counts and hold window are
//!   therefore evaluated only over substeps simulated under its current mode (this also keeps a
//!   stale `route_progress` of the previous route from completing the next move).
//! - Failure ends the episode: the world becomes inactive and frozen; downstream actions stay
//!   `pending` (never started, `start_s = null`); an action of another branch that was still running
//!   stays `running` with `end_s = null` (interrupted).
//!
//! Layout: `abi` (snapshot fields, routes, robots, modes, skills: the ABI shared with the
//! simulators), `load` (compiled plan JSON → action arrays, rules `execute.*`), `step` (the state
//! machine), `results` (per-world results). Everything public is re-exported here, so paths stay
//! `guidefetch_core::execute::...`.
mod abi;
mod load;
mod repair;
mod results;
mod step;

pub use abi::{field, Mode, Skill, MODES, NFIELD, NROBOT, NROUTE, ROBOTS, ROUTES, SKILLS, SNAPSHOT_FIELDS};
pub use load::WorldSpec;
pub use repair::{Feedback, FailedAction, GateReading};
pub use results::{
    ActionResult, HoldTrace, LiftMeasurements, PathsM, SegmentsM, Terminal, Transition, WorldResult, TRACE_EVERY_FRAMES,
};


use crate::config::GateConfig;
use crate::error::{Error, Result};
use crate::gates::{Gate, HoldVerdict, HoldWindow};
use abi::Target;

/// Runtime state of one action (paper Eq. 2): the record's type, so a result's states are the
/// record's by construction.
pub use crate::record::ActionState;

/// Per-world commands for the next control tick (flat, row-major; robot index is the minor axis).
#[derive(Debug, Clone, PartialEq)]
pub struct Commands {
    /// `(nworld, 2)` mode codes.
    pub mode: Vec<i32>,
    /// `(nworld, 2)` route id for NAVIGATE/MOVE/CARRY, −1 otherwise.
    pub route: Vec<i32>,
    /// `(nworld, 2)` seconds since the current mode started.
    pub mode_elapsed_s: Vec<f64>,
    /// `(nworld,)` world still running.
    pub active: Vec<bool>,
    /// `(nworld,)` object pose follows the end effector.
    pub sync_object: Vec<bool>,
}

/// Cold per-action metadata, only read when writing results.
#[derive(Debug, Clone)]
struct ActionMeta {
    id: String,
    step: i64,
    robot: &'static str,
    skill: String,
    target: String,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Event {
    None,
    Succeeded,
    Failed(Failure),
}

/// First failed gate of a world whose snapshot held NaN or infinity (the id of
/// [`Gate::SnapshotNonFinite`]).
pub const GATE_NON_FINITE: &str = Gate::SnapshotNonFinite.id();

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Failure {
    Gate(Gate),
    Hold(HoldVerdict),
}

const B_VISIT: usize = 0;
const B_PICKUP: usize = 1;
const B_GRASP: usize = 2;
const B_LIFT: usize = 3;
const B_RETAIN: usize = 4;
const B_DELIVERY: usize = 5;

/// Batched executor over `nworld` worlds. Hot state is struct-of-arrays: per-world vectors indexed
/// by `w`, per-robot vectors by `w * NROBOT + r`, actions flat with per-world ranges.
#[derive(Debug, Clone)]
pub struct Executor {
    cfg: GateConfig,
    dt_s: f64,
    nworld: usize,
    stage_frames: u32,
    approach_frames: u32,
    close_frames: u32,
    lift_frames: u32,
    hold_frames: u32,
    /// `(nworld, NROUTE, 2)` final waypoint of each route.
    route_end_xy: Vec<f64>,
    schedules: Vec<String>,

    // actions (flat over the batch; world w's are `w_act[w]`, a repair appends a new range)
    act_off: Vec<usize>,
    w_act: Vec<std::ops::Range<usize>>,
    act_robot: Vec<u8>,
    act_skill: Vec<Skill>,
    act_target: Vec<Target>,
    act_route: Vec<i32>,
    act_timeout_s: Vec<f64>,
    act_dep_off: Vec<usize>,
    act_deps: Vec<usize>,
    act_state: Vec<ActionState>,
    act_start_s: Vec<f64>,
    act_end_s: Vec<f64>,
    act_meta: Vec<ActionMeta>,

    // robots (w * NROBOT + r)
    rb_has_actions: Vec<bool>,
    rb_action: Vec<i32>,
    rb_mode: Vec<Mode>,
    rb_route: Vec<i32>,
    rb_mode_start_s: Vec<f64>,
    rb_epoch: Vec<u32>,
    rb_cmd_epoch: Vec<u32>,
    rb_cmd_route: Vec<i32>,
    rb_phase_frames: Vec<u32>,
    rb_last_xy: Vec<[f64; 2]>,
    rb_path_m: Vec<f64>,

    // worlds
    w_active: Vec<bool>,
    w_started: Vec<bool>,
    w_sync: Vec<bool>,
    w_time_s: Vec<f64>,
    w_remaining: Vec<u32>,
    w_visit_action: Vec<usize>,
    w_z0: Vec<f64>,
    w_peak_rise_m: Vec<f64>,
    w_lift_frames_seen: Vec<u32>,
    w_hold: Vec<HoldWindow>,
    w_hold_evaluated: Vec<bool>,
    w_trace: Vec<HoldTrace>,
    w_trace_frames: Vec<u32>,
    w_terminal: Vec<[bool; 6]>,
    w_first_failed: Vec<Option<Gate>>,
    w_failed_checks: Vec<Vec<Gate>>,
    w_failed_action: Vec<Option<usize>>,
    w_makespan_s: Vec<Option<f64>>,
    w_segment_m: Vec<[f64; NROUTE]>,
    w_segment_used: Vec<[bool; NROUTE]>,
    w_transitions: Vec<Vec<Transition>>,

    // replanning (`repair.rs`): repairs allowed per episode, repairs requested so far, the
    // feedback of a world waiting for its repair, its last row, and its scene's target ids
    replan_max: Vec<u32>,
    w_attempts: Vec<u32>,
    w_feedback: Vec<Option<Feedback>>,
    w_last_row: Vec<[f64; NFIELD]>,
    w_z0_at_approach: Vec<bool>,
    w_ids: Vec<[String; 3]>,

    commands: Commands,
}

impl Executor {
    /// Build the batch. All plan problems of all worlds are reported together
    /// (`Error::Validation`, rules `execute.*`); list-length and array-size mismatches are
    /// `Error::Shape`, bad thresholds `Error::Config`.
    pub fn new(worlds: &[WorldSpec<'_>], cfg: GateConfig, route_end_xy: &[f64], dt_s: f64) -> Result<Self> {
        cfg.validate()?;
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(Error::Config(format!("dt_s: expected a finite value > 0, found {dt_s}")));
        }
        let nworld = worlds.len();
        if route_end_xy.len() != nworld * NROUTE * 2 {
            return Err(Error::Shape(format!(
                "route_end_xy: expected shape ({nworld}, {NROUTE}, 2) = {} values, found {} values",
                nworld * NROUTE * 2,
                route_end_xy.len()
            )));
        }
        let nrb = nworld * NROBOT;
        let mut ex = Executor {
            stage_frames: GateConfig::frames(cfg.stage_s, dt_s),
            approach_frames: GateConfig::frames(cfg.approach_s, dt_s),
            close_frames: GateConfig::frames(cfg.close_timeout_s, dt_s),
            lift_frames: GateConfig::frames(cfg.lift_s, dt_s),
            hold_frames: GateConfig::frames(cfg.hold_s, dt_s),
            cfg,
            dt_s,
            nworld,
            route_end_xy: route_end_xy.to_vec(),
            schedules: Vec::with_capacity(nworld),
            act_off: vec![0],
            act_robot: Vec::new(),
            act_skill: Vec::new(),
            act_target: Vec::new(),
            act_route: Vec::new(),
            act_timeout_s: Vec::new(),
            act_dep_off: vec![0],
            act_deps: Vec::new(),
            act_state: Vec::new(),
            act_start_s: Vec::new(),
            act_end_s: Vec::new(),
            act_meta: Vec::new(),
            rb_has_actions: vec![false; nrb],
            rb_action: vec![-1; nrb],
            rb_mode: vec![Mode::Parked; nrb],
            rb_route: vec![-1; nrb],
            rb_mode_start_s: vec![0.0; nrb],
            rb_epoch: vec![0; nrb],
            rb_cmd_epoch: vec![0; nrb],
            rb_cmd_route: vec![-1; nrb],
            rb_phase_frames: vec![0; nrb],
            rb_last_xy: vec![[f64::NAN; 2]; nrb],
            rb_path_m: vec![0.0; nrb],
            w_active: vec![false; nworld],
            w_started: vec![false; nworld],
            w_sync: vec![false; nworld],
            w_time_s: vec![0.0; nworld],
            w_remaining: vec![0; nworld],
            w_visit_action: vec![usize::MAX; nworld],
            w_z0: vec![f64::NAN; nworld],
            w_peak_rise_m: vec![f64::NEG_INFINITY; nworld],
            w_lift_frames_seen: vec![0; nworld],
            w_hold: vec![HoldWindow::default(); nworld],
            w_hold_evaluated: vec![false; nworld],
            w_trace: vec![HoldTrace { every_frames: TRACE_EVERY_FRAMES, ..HoldTrace::default() }; nworld],
            w_trace_frames: vec![0; nworld],
            w_terminal: vec![[false; 6]; nworld],
            w_first_failed: vec![None; nworld],
            w_failed_checks: vec![Vec::new(); nworld],
            w_failed_action: vec![None; nworld],
            w_makespan_s: vec![None; nworld],
            w_segment_m: vec![[0.0; NROUTE]; nworld],
            w_segment_used: vec![[false; NROUTE]; nworld],
            w_transitions: Vec::with_capacity(nworld),
            w_act: Vec::with_capacity(nworld),
            replan_max: vec![0; nworld],
            w_attempts: vec![0; nworld],
            w_feedback: vec![None; nworld],
            w_last_row: vec![[0.0; NFIELD]; nworld],
            w_z0_at_approach: vec![false; nworld],
            w_ids: worlds.iter().map(|s| [s.pickup_id.to_string(), s.final_id.to_string(), s.object_id.to_string()]).collect(),
            commands: Commands {
                mode: vec![Mode::Parked as i32; nrb],
                route: vec![-1; nrb],
                mode_elapsed_s: vec![0.0; nrb],
                active: vec![false; nworld],
                sync_object: vec![false; nworld],
            },
        };
        let mut violations = Vec::new();
        for (w, spec) in worlds.iter().enumerate() {
            ex.add_world(w, spec, &mut violations);
            ex.w_transitions.push(Vec::with_capacity(24));
        }
        if !violations.is_empty() {
            return Err(Error::Validation(violations));
        }
        ex.w_act = (0..nworld).map(|w| ex.act_off[w]..ex.act_off[w + 1]).collect();
        ex.write_commands();
        Ok(ex)
    }

    pub fn nworld(&self) -> usize {
        self.nworld
    }

    pub fn config(&self) -> &GateConfig {
        &self.cfg
    }

    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// True when no world is active.
    pub fn done(&self) -> bool {
        !self.w_active.iter().any(|&a| a)
    }

    /// Commands from the last `step` (or the initial ones before any step).
    pub fn commands(&self) -> &Commands {
        &self.commands
    }
}

/// Fixtures shared by the unit tests of `load` and `step`.
#[cfg(test)]
mod test_support {
    use super::WorldSpec;

    /// A parallel plan over stations `P` (pickup), `F` (final) and object `O`.
    pub(super) const PAR: &str = r#"{"actions":[
      {"id":"a1","step":1,"robot":"guider","skill":"navigate","target":"F","params":{},"deps":[]},
      {"id":"a2","step":1,"robot":"fetcher","skill":"move","target":"P","params":{},"deps":[]},
      {"id":"a3","step":2,"robot":"fetcher","skill":"grasp","target":"O","params":{},"deps":["a2"]},
      {"id":"a4","step":3,"robot":"fetcher","skill":"carry","target":"O","params":{"destination":"F"},"deps":["a3"]}],
      "levels":[["a1","a2"],["a3"],["a4"]]}"#;

    pub(super) fn spec<'a>(plan: &'a str, schedule: &'a str) -> WorldSpec<'a> {
        WorldSpec { plan_json: plan, schedule, pickup_id: "P", final_id: "F", object_id: "O" }
    }

    /// Route ends of `n` worlds.
    pub(super) fn ends(n: usize) -> Vec<f64> {
        (0..n).flat_map(|_| [5.0, 0.0, 5.0, 1.0, 2.0, 3.0, 2.0, 3.0, 5.0, 1.0]).collect()
    }
}
