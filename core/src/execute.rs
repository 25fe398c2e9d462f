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
use serde::{Deserialize, Serialize};

use crate::config::GateConfig;
use crate::error::{Error, Result, Violation};
use crate::gates::{self, HoldVerdict, HoldWindow};

/// Snapshot field columns, in order (exported to Python as `SNAPSHOT_FIELDS`).
pub const SNAPSHOT_FIELDS: [&str; NFIELD] = [
    "time_s",
    "guider_x",
    "guider_y",
    "fetcher_x",
    "fetcher_y",
    "guider_route_progress",
    "fetcher_route_progress",
    "stator_contact",
    "jaw_contact",
    "object_x",
    "object_y",
    "object_z",
    "object_qw",
    "object_qx",
    "object_qy",
    "object_qz",
    "separation_m",
    "ee_x",
    "ee_y",
    "ee_z",
    "grasp_ref_x",
    "grasp_ref_y",
    "grasp_ref_z",
];
pub const NFIELD: usize = 23;

/// Column indices into one snapshot row.
pub mod field {
    pub const TIME_S: usize = 0;
    /// Root x of robot r is at `ROOT_X[r]`, y at `ROOT_X[r] + 1`.
    pub const ROOT_X: [usize; 2] = [1, 3];
    /// Route progress of robot r.
    pub const ROUTE_PROGRESS: [usize; 2] = [5, 6];
    pub const STATOR_CONTACT: usize = 7;
    pub const JAW_CONTACT: usize = 8;
    pub const OBJECT_X: usize = 9;
    pub const OBJECT_Z: usize = 11;
    pub const OBJECT_QW: usize = 12;
    pub const SEPARATION_M: usize = 16;
    pub const EE_X: usize = 17;
    pub const GRASP_REF_X: usize = 20;
}

/// Route enumeration (index = route id).
pub const ROUTES: [&str; NROUTE] = [
    "guider.start_final",
    "fetcher.start_final",
    "fetcher.final_pickup",
    "fetcher.start_pickup",
    "fetcher.pickup_final",
];
pub const NROUTE: usize = 5;

/// Robot index = column of the `mode` / `route` command arrays.
pub const ROBOTS: [&str; NROBOT] = ["guider", "fetcher"];
pub const NROBOT: usize = 2;

/// Robot modes (command codes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i32)]
pub enum Mode {
    Idle = 0,
    Navigate = 1,
    Move = 2,
    Stage = 3,
    Approach = 4,
    Close = 5,
    Lift = 6,
    Hold = 7,
    Carry = 8,
    Parked = 9,
    Done = 10,
}

/// Mode names by code (exported to Python as `MODES`).
pub const MODES: [&str; 11] =
    ["IDLE", "NAVIGATE", "MOVE", "STAGE", "APPROACH", "CLOSE", "LIFT", "HOLD", "CARRY", "PARKED", "DONE"];

impl Mode {
    pub fn name(self) -> &'static str {
        MODES[self as usize]
    }
}

/// Runtime state of one action (paper Eq. 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ActionState {
    Pending,
    Running,
    Succeeded,
    Failed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Skill {
    Navigate,
    Move,
    Grasp,
    Carry,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Station {
    Start,
    Pickup,
    Final,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Target {
    Pickup,
    Final,
    Object,
}

/// Route id for a robot moving between stations, if the registry has that route.
fn route_for(robot: usize, from: Station, to: Station) -> Option<usize> {
    match (robot, from, to) {
        (0, Station::Start, Station::Final) => Some(0),
        (1, Station::Start, Station::Final) => Some(1),
        (1, Station::Final, Station::Pickup) => Some(2),
        (1, Station::Start, Station::Pickup) => Some(3),
        (1, Station::Pickup, Station::Final) => Some(4),
        _ => None,
    }
}

// ---------------------------------------------------------------- compiled plan input

/// The compiled plan JSON (`compile_plan` output), read with local types so the executor depends
/// only on the documented shape.
#[derive(Debug, Deserialize)]
struct CompiledPlan {
    actions: Vec<CompiledAction>,
    #[serde(default)]
    #[allow(dead_code)]
    levels: Vec<Vec<String>>,
}

#[derive(Debug, Deserialize)]
struct CompiledAction {
    id: String,
    step: i64,
    robot: String,
    skill: String,
    target: String,
    #[serde(default)]
    params: serde_json::Map<String, serde_json::Value>,
    #[serde(default)]
    deps: Vec<String>,
}

/// One world's inputs. `plan_json` is a compiled plan, or `""` for a plan-invalid world (never
/// simulated, recorded with `first_failed_gate = "plan.invalid"`). The three ids name this scene's
/// pickup station, final station and object, so targets map to stations without the registry.
#[derive(Debug, Clone, Copy)]
pub struct WorldSpec<'a> {
    pub plan_json: &'a str,
    pub schedule: &'a str,
    pub pickup_id: &'a str,
    pub final_id: &'a str,
    pub object_id: &'a str,
}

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

/// First failed gate of a world whose snapshot held NaN or infinity.
pub const GATE_NON_FINITE: &str = "snapshot.non_finite";

#[derive(Debug, Clone, Copy, PartialEq)]
enum Failure {
    Gate(&'static str),
    Hold(HoldVerdict),
}

/// One mode change of one robot, timestamped with the substep's `time_s`.
#[derive(Debug, Clone, Serialize)]
pub struct Transition {
    pub robot: &'static str,
    pub mode: &'static str,
    /// Route name for NAVIGATE/MOVE/CARRY, null otherwise.
    pub route: Option<&'static str>,
    pub time_s: f64,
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

    // actions (flat over the batch)
    act_off: Vec<usize>,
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
    w_first_failed: Vec<Option<&'static str>>,
    w_failed_checks: Vec<Vec<&'static str>>,
    w_failed_action: Vec<Option<usize>>,
    w_makespan_s: Vec<Option<f64>>,
    w_segment_m: Vec<[f64; NROUTE]>,
    w_segment_used: Vec<[bool; NROUTE]>,
    w_transitions: Vec<Vec<Transition>>,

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
        ex.write_commands();
        Ok(ex)
    }

    fn add_world(&mut self, w: usize, spec: &WorldSpec<'_>, violations: &mut Vec<Violation>) {
        let here = |m: String| format!("world {w}: {m}");
        match spec.schedule {
            "sequential" | "parallel" => {}
            s => violations.push(Violation::new(
                "execute.schedule",
                here(format!("expected schedule \"sequential\" or \"parallel\", found {s:?}")),
            )),
        }
        self.schedules.push(spec.schedule.to_string());
        if spec.plan_json.is_empty() {
            // plan-invalid: never simulated, counted as a failure
            self.w_first_failed[w] = Some("plan.invalid");
            self.w_failed_checks[w] = vec!["plan.invalid"];
            self.act_off.push(self.act_state.len());
            return;
        }
        let plan: CompiledPlan = match serde_json::from_str(spec.plan_json) {
            Ok(p) => p,
            Err(e) => {
                violations.push(Violation::new(
                    "execute.plan_json",
                    here(format!("expected a compiled plan {{\"actions\": [...], \"levels\": [...]}}, found invalid JSON: {e}")),
                ));
                self.act_off.push(self.act_state.len());
                return;
            }
        };
        let n = plan.actions.len();
        let before = violations.len();
        if n == 0 || n > 64 {
            violations.push(Violation::new(
                "execute.plan_size",
                here(format!("expected 1..=64 actions, found {n}")),
            ));
            self.act_off.push(self.act_state.len());
            return;
        }
        // local decode
        let mut robot = vec![0usize; n];
        let mut skill = vec![Skill::Move; n];
        let mut target = vec![Target::Object; n];
        let mut deps: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (i, a) in plan.actions.iter().enumerate() {
            let at = |m: String| here(format!("action {:?}: {m}", a.id));
            if plan.actions[..i].iter().any(|b| b.id == a.id) {
                violations.push(Violation::new("execute.action_id", at("duplicate action id".into())));
            }
            robot[i] = match a.robot.as_str() {
                "guider" => 0,
                "fetcher" => 1,
                r => {
                    violations.push(Violation::new(
                        "execute.robot",
                        at(format!("expected robot \"guider\" or \"fetcher\", found {r:?}")),
                    ));
                    0
                }
            };
            skill[i] = match a.skill.as_str() {
                "navigate" => Skill::Navigate,
                "move" => Skill::Move,
                "grasp" => Skill::Grasp,
                "carry" => Skill::Carry,
                s => {
                    violations.push(Violation::new(
                        "execute.skill",
                        at(format!("expected skill navigate|move|grasp|carry, found {s:?}")),
                    ));
                    Skill::Move
                }
            };
            let t = a.target.as_str();
            let want_object = matches!(skill[i], Skill::Grasp | Skill::Carry);
            target[i] = if want_object {
                if t != spec.object_id {
                    violations.push(Violation::new(
                        "execute.target",
                        at(format!("expected object {:?}, found {t:?}", spec.object_id)),
                    ));
                }
                Target::Object
            } else if t == spec.pickup_id {
                Target::Pickup
            } else if t == spec.final_id {
                Target::Final
            } else {
                violations.push(Violation::new(
                    "execute.target",
                    at(format!(
                        "expected pickup station {:?} or final station {:?}, found {t:?}",
                        spec.pickup_id, spec.final_id
                    )),
                ));
                Target::Final
            };
            if skill[i] == Skill::Carry {
                if let Some(d) = a.params.get("destination") {
                    if d.as_str() != Some(spec.final_id) {
                        violations.push(Violation::new(
                            "execute.target",
                            at(format!("expected carry destination {:?}, found {d}", spec.final_id)),
                        ));
                    }
                }
            }
            if want_object && robot[i] != 1 {
                violations.push(Violation::new(
                    "execute.robot",
                    at(format!("expected {} by the fetcher, found {:?}", a.skill, a.robot)),
                ));
            }
            for d in &a.deps {
                match plan.actions.iter().position(|b| &b.id == d) {
                    Some(j) if j != i => deps[i].push(j),
                    _ => violations.push(Violation::new(
                        "execute.deps",
                        at(format!("expected dependencies on other action ids of this plan, found {d:?}")),
                    )),
                }
            }
        }
        // topological order (lowest index first among ready actions) and ancestor sets
        let mut order = Vec::with_capacity(n);
        let mut placed = vec![false; n];
        let mut ancestors = vec![0u64; n];
        while order.len() < n {
            let Some(i) = (0..n).find(|&i| !placed[i] && deps[i].iter().all(|&d| placed[d])) else {
                violations.push(Violation::new(
                    "execute.deps",
                    here("expected an acyclic dependency graph, found a cycle".into()),
                ));
                break;
            };
            placed[i] = true;
            ancestors[i] = deps[i].iter().fold(0u64, |acc, &d| acc | ancestors[d] | (1u64 << d));
            order.push(i);
        }
        // each robot's actions must form a chain of the DAG, so its station sequence (and thus every
        // route) is fixed before execution
        let mut route = vec![-1i32; n];
        if order.len() == n && violations.len() == before {
            for (r, robot_name) in ROBOTS.iter().enumerate() {
                let mut station = Station::Start;
                let mut prev: Option<usize> = None;
                for &i in order.iter().filter(|&&i| robot[i] == r) {
                    let at = |m: String| here(format!("action {:?}: {m}", plan.actions[i].id));
                    if let Some(p) = prev {
                        if ancestors[i] & (1u64 << p) == 0 {
                            violations.push(Violation::new(
                                "execute.robot_order",
                                at(format!(
                                    "expected to depend (transitively) on {:?}, the previous action of the {}, found no such dependency",
                                    plan.actions[p].id, robot_name
                                )),
                            ));
                        }
                    }
                    prev = Some(i);
                    let dest = match (skill[i], target[i]) {
                        (Skill::Navigate | Skill::Move, Target::Pickup) => Some(Station::Pickup),
                        (Skill::Navigate | Skill::Move, _) => Some(Station::Final),
                        (Skill::Carry, _) => Some(Station::Final),
                        (Skill::Grasp, _) => None,
                    };
                    if matches!(skill[i], Skill::Grasp | Skill::Carry) && station != Station::Pickup {
                        violations.push(Violation::new(
                            "execute.station",
                            at(format!("expected the fetcher at the pickup station, found it at {station:?}")),
                        ));
                    }
                    if let Some(to) = dest {
                        match route_for(r, station, to) {
                            Some(id) => {
                                route[i] = id as i32;
                                let e = &self.route_end_xy[(w * NROUTE + id) * 2..(w * NROUTE + id) * 2 + 2];
                                if !(e[0].is_finite() && e[1].is_finite()) {
                                    violations.push(Violation::new(
                                        "execute.route_end",
                                        at(format!("expected a finite route_end_xy[{w}, {id}] ({}), found {e:?}", ROUTES[id])),
                                    ));
                                }
                            }
                            None => violations.push(Violation::new(
                                "execute.route",
                                at(format!(
                                    "expected a registered route for the {robot_name} from {station:?} to {to:?}, found none"
                                )),
                            )),
                        }
                        station = to;
                    }
                }
            }
            // objectives of Eq. 6 must each have an action
            let visit = order
                .iter()
                .copied()
                .find(|&i| matches!(skill[i], Skill::Navigate | Skill::Move) && target[i] == Target::Final);
            let count = |s: Skill| skill.iter().filter(|&&k| k == s).count();
            let has_pickup = (0..n).any(|i| matches!(skill[i], Skill::Navigate | Skill::Move) && target[i] == Target::Pickup);
            if visit.is_none() || !has_pickup || count(Skill::Grasp) != 1 || count(Skill::Carry) != 1 {
                violations.push(Violation::new(
                    "execute.objectives",
                    here("expected a visit to the final station, a move to the pickup station, one grasp and one carry, found a plan missing one".into()),
                ));
            }
            let guider_acts = robot.iter().filter(|&&r| r == 0).count();
            if (spec.schedule == "sequential") != (guider_acts == 0) {
                violations.push(Violation::new(
                    "execute.schedule",
                    here(format!("expected guider actions only in a parallel plan, found {guider_acts} under {:?}", spec.schedule)),
                ));
            }
            if let Some(v) = visit {
                self.w_visit_action[w] = self.act_state.len() + v;
            }
        }
        if violations.len() != before {
            self.act_off.push(self.act_state.len());
            return;
        }
        let base = self.act_state.len();
        for (i, a) in plan.actions.iter().enumerate() {
            self.act_robot.push(robot[i] as u8);
            self.act_skill.push(skill[i]);
            self.act_target.push(target[i]);
            self.act_route.push(route[i]);
            self.act_timeout_s.push(match skill[i] {
                Skill::Navigate => self.cfg.navigate_timeout_s,
                Skill::Move => self.cfg.move_timeout_s,
                Skill::Carry => self.cfg.carry_timeout_s,
                // grasp is bounded by its own phase windows
                Skill::Grasp => f64::INFINITY,
            });
            self.act_deps.extend(deps[i].iter().map(|&d| base + d));
            self.act_dep_off.push(self.act_deps.len());
            self.act_state.push(ActionState::Pending);
            self.act_start_s.push(f64::NAN);
            self.act_end_s.push(f64::NAN);
            self.act_meta.push(ActionMeta {
                id: a.id.clone(),
                step: a.step,
                robot: ROBOTS[robot[i]],
                skill: a.skill.clone(),
                target: a.target.clone(),
            });
            self.rb_has_actions[w * NROBOT + robot[i]] = true;
        }
        self.act_off.push(self.act_state.len());
        self.w_remaining[w] = n as u32;
        self.w_active[w] = true;
        for r in 0..NROBOT {
            let k = w * NROBOT + r;
            self.rb_mode[k] = if self.rb_has_actions[k] { Mode::Idle } else { Mode::Parked };
        }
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

    /// Advance every active world over one snapshot `(nworld, nsub, NFIELD)` given as a flat
    /// row-major slice and its shape. Returns the commands for the next tick.
    pub fn step(&mut self, snapshot: &[f64], shape: [usize; 3]) -> Result<&Commands> {
        self.step_worlds(snapshot, shape, None)
    }

    /// As [`Executor::step`], advancing only the active worlds with `advance[w]` true; the others
    /// keep their clock, modes and commands, and their rows are not read. Each world keeps its own
    /// mission clock, so worlds may be stepped at different mission times (event stepping).
    pub fn step_worlds(&mut self, snapshot: &[f64], shape: [usize; 3], advance: Option<&[bool]>) -> Result<&Commands> {
        if let Some(a) = advance {
            if a.len() != self.nworld {
                return Err(Error::Shape(format!("advance: expected {} flags (one per world), found {}", self.nworld, a.len())));
            }
        }
        let stepped = |w: usize| advance.map_or(true, |a| a[w]);
        let [nw, nsub, nf] = shape;
        if nw != self.nworld || nf != NFIELD || nsub == 0 || snapshot.len() != nw * nsub * nf {
            return Err(Error::Shape(format!(
                "snapshot: expected shape ({}, nsub >= 1, {NFIELD}) with {} values per substep, found shape ({nw}, {nsub}, {nf}) with {} values",
                self.nworld,
                NFIELD,
                snapshot.len()
            )));
        }
        // Validate time before mutating anything, so a bad snapshot leaves the batch untouched.
        for w in 0..self.nworld {
            if !self.w_active[w] || !stepped(w) {
                continue;
            }
            let base = w * nsub * NFIELD;
            let t0 = snapshot[base + field::TIME_S];
            if !t0.is_finite() || (self.w_started[w] && t0 <= self.w_time_s[w]) {
                return Err(Error::Shape(format!(
                    "snapshot time_s of world {w}, substep 0: expected finite and later than the previous substep ({}), found {t0}",
                    self.w_time_s[w]
                )));
            }
        }
        for w in 0..self.nworld {
            if self.w_active[w] && stepped(w) {
                let rows = &snapshot[w * nsub * NFIELD..(w + 1) * nsub * NFIELD];
                self.step_world(w, rows, nsub);
            }
        }
        self.write_commands();
        Ok(&self.commands)
    }

    fn step_world(&mut self, w: usize, rows: &[f64], nsub: usize) {
        if !self.w_started[w] {
            self.w_started[w] = true;
            let row = &rows[..NFIELD];
            self.release(w, row[field::TIME_S], row);
        }
        for k in 0..nsub {
            let row = &rows[k * NFIELD..(k + 1) * NFIELD];
            let t = row[field::TIME_S];
            self.w_time_s[w] = t;
            if row.iter().any(|v| !v.is_finite()) {
                // A diverged or corrupted simulation passes no gate and never enters a measurement:
                // the world ends here with a named check (measurements keep their finite frames).
                self.fail_non_finite(w, t);
                return;
            }
            self.accumulate_paths(w, row);
            let mut events = [Event::None; NROBOT];
            for (r, ev) in events.iter_mut().enumerate() {
                let rb = w * NROBOT + r;
                // only substeps simulated under the robot's current mode count (see module doc)
                if self.rb_action[rb] >= 0 && self.rb_epoch[rb] == self.rb_cmd_epoch[rb] {
                    *ev = self.eval_robot(w, r, row, t);
                }
            }
            let mut any_success = false;
            let mut any_failure = false;
            for (r, ev) in events.iter().enumerate() {
                match *ev {
                    Event::None => {}
                    Event::Succeeded => {
                        self.succeed(w, r, t);
                        any_success = true;
                    }
                    Event::Failed(f) => {
                        self.fail_action(w, r, t, f);
                        any_failure = true;
                    }
                }
            }
            if any_failure {
                self.end_world(w, t, false);
                return;
            }
            if self.w_remaining[w] == 0 {
                self.end_world(w, t, true);
                return;
            }
            if any_success {
                self.release(w, t, row);
            }
            if t >= self.cfg.episode_timeout_s {
                self.record_failure(w, "episode.timeout", None);
                self.end_world(w, t, false);
                return;
            }
        }
    }

    fn accumulate_paths(&mut self, w: usize, row: &[f64]) {
        for r in 0..NROBOT {
            let rb = w * NROBOT + r;
            if !self.rb_has_actions[rb] {
                continue; // parked robot: no path
            }
            let xy = [row[field::ROOT_X[r]], row[field::ROOT_X[r] + 1]];
            let last = self.rb_last_xy[rb];
            let d = gates::planar_distance_m(xy[0], xy[1], last[0], last[1]);
            if d.is_finite() {
                self.rb_path_m[rb] += d;
                let route = self.rb_cmd_route[rb];
                if route >= 0 {
                    self.w_segment_m[w][route as usize] += d;
                }
            }
            self.rb_last_xy[rb] = xy;
        }
    }

    /// Evaluate robot `r`'s running action at one substep; advances internal grasp phases.
    fn eval_robot(&mut self, w: usize, r: usize, row: &[f64], t: f64) -> Event {
        let rb = w * NROBOT + r;
        let a = self.rb_action[rb] as usize;
        match self.rb_mode[rb] {
            Mode::Navigate | Mode::Move => {
                let route = self.rb_route[rb] as usize;
                let e = (w * NROUTE + route) * 2;
                let x = field::ROOT_X[r];
                let arrived = gates::arrived(row[x], row[x + 1], self.route_end_xy[e], self.route_end_xy[e + 1], self.cfg.arrival_radius_m);
                let ok = match self.act_target[a] {
                    Target::Pickup => arrived && gates::route_complete(row[field::ROUTE_PROGRESS[r]]),
                    _ => arrived,
                };
                if ok {
                    Event::Succeeded
                } else {
                    self.timeout_check(a, t)
                }
            }
            Mode::Carry => {
                let route = self.rb_route[rb] as usize;
                let e = (w * NROUTE + route) * 2;
                let x = field::ROOT_X[r];
                let arrived = gates::arrived(row[x], row[x + 1], self.route_end_xy[e], self.route_end_xy[e + 1], self.cfg.arrival_radius_m);
                if gates::delivered(arrived, self.w_sync[w], grasp_ref_distance(row), &self.cfg) {
                    self.w_terminal[w][B_DELIVERY] = true;
                    Event::Succeeded
                } else {
                    self.timeout_check(a, t)
                }
            }
            Mode::Stage => {
                self.rb_phase_frames[rb] += 1;
                if self.rb_phase_frames[rb] >= self.stage_frames {
                    self.set_mode(w, r, Mode::Approach, -1, t);
                }
                Event::None
            }
            Mode::Approach => {
                self.rb_phase_frames[rb] += 1;
                if self.rb_phase_frames[rb] >= self.approach_frames {
                    self.set_mode(w, r, Mode::Close, -1, t);
                }
                Event::None
            }
            Mode::Close => {
                self.rb_phase_frames[rb] += 1;
                if gates::bilateral_contact(row[field::STATOR_CONTACT], row[field::JAW_CONTACT]) {
                    self.w_terminal[w][B_GRASP] = true;
                    self.set_mode(w, r, Mode::Lift, -1, t);
                    Event::None
                } else if self.rb_phase_frames[rb] >= self.close_frames {
                    Event::Failed(Failure::Gate("grasp.bilateral_contact"))
                } else {
                    Event::None
                }
            }
            Mode::Lift => {
                self.rb_phase_frames[rb] += 1;
                self.w_lift_frames_seen[w] += 1;
                let rise = gates::rise_m(row[field::OBJECT_Z], self.w_z0[w]);
                self.w_peak_rise_m[w] = max_nan(self.w_peak_rise_m[w], rise);
                self.trace(w, t, row, rise, false);
                if self.rb_phase_frames[rb] >= self.lift_frames {
                    if gates::lift_passes(self.w_peak_rise_m[w], &self.cfg) {
                        self.w_terminal[w][B_LIFT] = true;
                        self.set_mode(w, r, Mode::Hold, -1, t);
                        Event::None
                    } else {
                        Event::Failed(Failure::Gate("lift.peak_rise"))
                    }
                } else {
                    Event::None
                }
            }
            Mode::Hold => {
                self.rb_phase_frames[rb] += 1;
                let rise = gates::rise_m(row[field::OBJECT_Z], self.w_z0[w]);
                self.w_peak_rise_m[w] = max_nan(self.w_peak_rise_m[w], rise);
                let q = field::OBJECT_QW;
                self.w_hold[w].push(
                    gates::bilateral_contact(row[field::STATOR_CONTACT], row[field::JAW_CONTACT]),
                    rise,
                    row[field::SEPARATION_M],
                    gates::tilt_deg(row[q], row[q + 1], row[q + 2], row[q + 3]),
                    grasp_ref_distance(row),
                );
                self.trace(w, t, row, rise, self.rb_phase_frames[rb] >= self.hold_frames);
                if self.rb_phase_frames[rb] >= self.hold_frames {
                    self.w_hold_evaluated[w] = true;
                    let verdict = self.w_hold[w].verdict(&self.cfg);
                    if verdict.passed() {
                        self.w_terminal[w][B_RETAIN] = true;
                        // synchronization starts only after contact, lift and hold passed
                        self.w_sync[w] = true;
                        Event::Succeeded
                    } else {
                        Event::Failed(Failure::Hold(verdict))
                    }
                } else {
                    Event::None
                }
            }
            Mode::Idle | Mode::Parked | Mode::Done => Event::None,
        }
    }

    /// One lift/hold frame into world `w`'s trace (every `TRACE_EVERY_FRAMES`-th, and `last`).
    fn trace(&mut self, w: usize, t: f64, row: &[f64], rise: f64, last: bool) {
        let k = self.w_trace_frames[w];
        self.w_trace_frames[w] += 1;
        if k % TRACE_EVERY_FRAMES != 0 && !last {
            return;
        }
        let q = field::OBJECT_QW;
        let round = |x: f64, scale: f64| (x * scale).round() / scale;
        let tr = &mut self.w_trace[w];
        tr.t_s.push(round(t, 1e6));
        tr.rise_m.push(round(rise, 1e7));
        tr.tilt_deg.push(round(gates::tilt_deg(row[q], row[q + 1], row[q + 2], row[q + 3]), 1e5));
        tr.grasp_ref_distance_m.push(round(grasp_ref_distance(row), 1e7));
        tr.bilateral_contact.push(gates::bilateral_contact(row[field::STATOR_CONTACT], row[field::JAW_CONTACT]));
    }

    #[inline]
    fn timeout_check(&self, a: usize, t: f64) -> Event {
        if t - self.act_start_s[a] >= self.act_timeout_s[a] {
            Event::Failed(Failure::Gate(match self.act_skill[a] {
                Skill::Navigate => "navigate.timeout",
                Skill::Move => "move.timeout",
                Skill::Carry => "carry.timeout",
                Skill::Grasp => "grasp.timeout",
            }))
        } else {
            Event::None
        }
    }

    fn set_mode(&mut self, w: usize, r: usize, mode: Mode, route: i32, t: f64) {
        let rb = w * NROBOT + r;
        self.rb_mode[rb] = mode;
        self.rb_route[rb] = route;
        self.rb_mode_start_s[rb] = t;
        self.rb_epoch[rb] = self.rb_epoch[rb].wrapping_add(1);
        self.rb_phase_frames[rb] = 0;
        let route_name = usize::try_from(route).ok().map(|i| ROUTES[i]);
        self.w_transitions[w].push(Transition { robot: ROBOTS[r], mode: mode.name(), route: route_name, time_s: t });
    }

    fn succeed(&mut self, w: usize, r: usize, t: f64) {
        let rb = w * NROBOT + r;
        let a = self.rb_action[rb] as usize;
        self.act_state[a] = ActionState::Succeeded;
        self.act_end_s[a] = t;
        self.rb_action[rb] = -1;
        self.w_remaining[w] -= 1;
        if a == self.w_visit_action[w] {
            self.w_terminal[w][B_VISIT] = true;
        }
        if matches!(self.act_skill[a], Skill::Navigate | Skill::Move) && self.act_target[a] == Target::Pickup {
            self.w_terminal[w][B_PICKUP] = true;
        }
    }

    fn fail_action(&mut self, w: usize, r: usize, t: f64, f: Failure) {
        let rb = w * NROBOT + r;
        let a = self.rb_action[rb] as usize;
        self.act_state[a] = ActionState::Failed;
        self.act_end_s[a] = t;
        self.rb_action[rb] = -1;
        match f {
            Failure::Gate(g) => self.record_failure(w, g, Some(a)),
            Failure::Hold(v) => {
                for g in v.failed() {
                    self.record_failure(w, g, Some(a));
                }
            }
        }
    }

    /// End world `w` because its snapshot holds a non-finite value (gate `snapshot.non_finite`),
    /// failing the running actions.
    fn fail_non_finite(&mut self, w: usize, t: f64) {
        let mut failed = false;
        for r in 0..NROBOT {
            if self.rb_action[w * NROBOT + r] >= 0 {
                self.fail_action(w, r, t, Failure::Gate(GATE_NON_FINITE));
                failed = true;
            }
        }
        if !failed {
            self.record_failure(w, GATE_NON_FINITE, None);
        }
        self.end_world(w, t, false);
    }

    fn record_failure(&mut self, w: usize, gate: &'static str, action: Option<usize>) {
        if self.w_first_failed[w].is_none() {
            self.w_first_failed[w] = Some(gate);
            self.w_failed_action[w] = action;
        }
        self.w_failed_checks[w].push(gate);
    }

    /// Start every pending action whose dependencies all succeeded and whose robot is idle
    /// (lowest index first), then put robots left without an action in IDLE or DONE.
    fn release(&mut self, w: usize, t: f64, row: &[f64]) {
        for a in self.act_off[w]..self.act_off[w + 1] {
            if self.act_state[a] != ActionState::Pending {
                continue;
            }
            let r = self.act_robot[a] as usize;
            let rb = w * NROBOT + r;
            if self.rb_action[rb] >= 0 {
                continue;
            }
            let deps_ok = self.act_deps[self.act_dep_off[a]..self.act_dep_off[a + 1]]
                .iter()
                .all(|&d| self.act_state[d] == ActionState::Succeeded);
            if !deps_ok {
                continue;
            }
            self.act_state[a] = ActionState::Running;
            self.act_start_s[a] = t;
            self.rb_action[rb] = a as i32;
            let route = self.act_route[a];
            match self.act_skill[a] {
                Skill::Navigate => self.set_mode(w, r, Mode::Navigate, route, t),
                Skill::Move => self.set_mode(w, r, Mode::Move, route, t),
                Skill::Carry => self.set_mode(w, r, Mode::Carry, route, t),
                Skill::Grasp => {
                    // rise is measured from the object height at grasp start
                    self.w_z0[w] = row[field::OBJECT_Z];
                    self.w_peak_rise_m[w] = f64::NEG_INFINITY;
                    self.w_hold[w] = HoldWindow::default();
                    self.set_mode(w, r, Mode::Stage, -1, t);
                }
            }
        }
        for r in 0..NROBOT {
            let rb = w * NROBOT + r;
            if !self.rb_has_actions[rb] || self.rb_action[rb] >= 0 {
                continue;
            }
            let pending = (self.act_off[w]..self.act_off[w + 1])
                .any(|a| self.act_robot[a] as usize == r && self.act_state[a] == ActionState::Pending);
            let mode = if pending { Mode::Idle } else { Mode::Done };
            if self.rb_mode[rb] != mode {
                self.set_mode(w, r, mode, -1, t);
            }
        }
    }

    fn end_world(&mut self, w: usize, t: f64, success: bool) {
        self.w_active[w] = false;
        self.w_time_s[w] = t;
        if success {
            debug_assert!(self.w_terminal[w].iter().all(|&b| b));
            // all actions succeeded; the last one ended now
            self.w_makespan_s[w] = Some(t);
        }
        for r in 0..NROBOT {
            let rb = w * NROBOT + r;
            if self.rb_has_actions[rb] && self.rb_mode[rb] != Mode::Done {
                self.set_mode(w, r, Mode::Done, -1, t);
            }
        }
    }

    fn write_commands(&mut self) {
        for w in 0..self.nworld {
            for r in 0..NROBOT {
                let rb = w * NROBOT + r;
                self.commands.mode[rb] = self.rb_mode[rb] as i32;
                self.commands.route[rb] = self.rb_route[rb];
                self.commands.mode_elapsed_s[rb] =
                    if self.w_started[w] { (self.w_time_s[w] - self.rb_mode_start_s[rb]).max(0.0) } else { 0.0 };
                // what the simulation runs from now on
                self.rb_cmd_epoch[rb] = self.rb_epoch[rb];
                self.rb_cmd_route[rb] = self.rb_route[rb];
                if self.rb_route[rb] >= 0 {
                    self.w_segment_used[w][self.rb_route[rb] as usize] = true;
                }
            }
            self.commands.active[w] = self.w_active[w];
            self.commands.sync_object[w] = self.w_sync[w];
        }
    }

    /// Per-world results (see `WorldResult`).
    pub fn results(&self) -> Vec<WorldResult> {
        (0..self.nworld).map(|w| self.world_result(w)).collect()
    }

    /// Per-world results as JSON strings.
    pub fn results_json(&self) -> Vec<String> {
        self.results()
            .iter()
            .map(|r| serde_json::to_string(r).unwrap_or_default())
            .collect()
    }

    fn world_result(&self, w: usize) -> WorldResult {
        let actions = (self.act_off[w]..self.act_off[w + 1])
            .map(|a| {
                let m = &self.act_meta[a];
                ActionResult {
                    id: m.id.clone(),
                    step: m.step,
                    robot: m.robot.to_string(),
                    skill: m.skill.clone(),
                    target: m.target.clone(),
                    state: self.act_state[a],
                    start_s: finite(self.act_start_s[a]),
                    end_s: finite(self.act_end_s[a]),
                }
            })
            .collect();
        let tb = self.w_terminal[w];
        let terminal = Terminal {
            b_visit: tb[B_VISIT],
            b_pickup: tb[B_PICKUP],
            b_grasp: tb[B_GRASP],
            b_lift: tb[B_LIFT],
            b_retain: tb[B_RETAIN],
            b_delivery: tb[B_DELIVERY],
        };
        let success = self.w_makespan_s[w].is_some() && self.w_first_failed[w].is_none() && tb.iter().all(|&b| b);
        let lift = (self.w_lift_frames_seen[w] > 0).then(|| {
            let h = &self.w_hold[w];
            let done = self.w_hold_evaluated[w];
            LiftMeasurements {
                peak_rise_m: finite(self.w_peak_rise_m[w]),
                retained_rise_m: if done { finite(h.retained_rise_m) } else { None },
                contact_fraction: if done { Some(h.contact_fraction()) } else { None },
                final_contact: if done { Some(h.final_contact) } else { None },
                min_separation_m: if done { finite(h.min_separation_m) } else { None },
                max_tilt_deg: if done { finite(h.max_tilt_deg) } else { None },
                max_grasp_ref_distance_m: if done { finite(h.max_grasp_ref_distance_m) } else { None },
            }
        });
        let g = w * NROBOT;
        let guider = self.rb_has_actions[g].then_some(self.rb_path_m[g]);
        let fetcher = self.rb_path_m[g + 1];
        let seg = |i: usize| self.w_segment_used[w][i].then_some(self.w_segment_m[w][i]);
        WorldResult {
            world: w,
            schedule: self.schedules[w].clone(),
            actions,
            terminal,
            success,
            first_failed_gate: self.w_first_failed[w].map(str::to_string),
            failed_action: self.w_failed_action[w].map(|a| self.act_meta[a].id.clone()),
            failed_checks: self.w_failed_checks[w].iter().map(|s| s.to_string()).collect(),
            makespan_s: if success { self.w_makespan_s[w] } else { None },
            sim_time_s: self.w_time_s[w],
            active: self.w_active[w],
            lift,
            hold_frames: self.w_hold[w].frames,
            paths_m: PathsM { guider, fetcher, total: fetcher + guider.unwrap_or(0.0) },
            segments_m: SegmentsM {
                guider_start_final: seg(0),
                fetcher_start_final: seg(1),
                fetcher_final_pickup: seg(2),
                fetcher_start_pickup: seg(3),
                fetcher_pickup_final: seg(4),
            },
            mode_transitions: self.w_transitions[w].clone(),
            hold_trace: (!self.w_trace[w].t_s.is_empty()).then(|| self.w_trace[w].clone()),
        }
    }
}

#[inline]
fn grasp_ref_distance(row: &[f64]) -> f64 {
    let e = field::EE_X;
    let g = field::GRASP_REF_X;
    gates::distance3_m([row[g], row[g + 1], row[g + 2]], [row[e], row[e + 1], row[e + 2]])
}

/// max that lets NaN through (a NaN measurement must not be hidden by an earlier good one).
#[inline]
fn max_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

#[inline]
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

// ---------------------------------------------------------------- results

/// One action's outcome, in the run record's `actions` shape.
#[derive(Debug, Clone, Serialize)]
pub struct ActionResult {
    pub id: String,
    pub step: i64,
    pub robot: String,
    pub skill: String,
    pub target: String,
    pub state: ActionState,
    pub start_s: Option<f64>,
    pub end_s: Option<f64>,
}

// Terminal booleans, lift/hold measurements, paths and segments are the run record's own types,
// so a world result copies into a record field for field.
pub use crate::record::{HoldTrace, LiftMeasurements, PathsM, SegmentsM, Terminal};

/// The lift/hold trace keeps every `TRACE_EVERY_FRAMES`-th frame (the 50 Hz control rate).
pub const TRACE_EVERY_FRAMES: u32 = 4;

/// One world's execution outcome (`results_json()` element).
#[derive(Debug, Clone, Serialize)]
pub struct WorldResult {
    pub world: usize,
    pub schedule: String,
    pub actions: Vec<ActionResult>,
    pub terminal: Terminal,
    pub success: bool,
    pub first_failed_gate: Option<String>,
    /// Id of the action whose gate failed first (null for plan.invalid / episode.timeout / success).
    pub failed_action: Option<String>,
    pub failed_checks: Vec<String>,
    pub makespan_s: Option<f64>,
    pub sim_time_s: f64,
    /// Still running (results read before `done()`).
    pub active: bool,
    /// Lift measurements, field for field the run record's `lift`.
    pub lift: Option<LiftMeasurements>,
    /// Physics frames evaluated in the hold window (`round(hold_s / dt_s)` once it completed).
    pub hold_frames: u32,
    pub paths_m: PathsM,
    pub segments_m: SegmentsM,
    pub mode_transitions: Vec<Transition>,
    /// The lift/hold trace, field for field the run record's `hold_trace` (None before LIFT).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hold_trace: Option<HoldTrace>,
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const PAR: &str = r#"{"actions":[
      {"id":"a1","step":1,"robot":"guider","skill":"navigate","target":"F","params":{},"deps":[]},
      {"id":"a2","step":1,"robot":"fetcher","skill":"move","target":"P","params":{},"deps":[]},
      {"id":"a3","step":2,"robot":"fetcher","skill":"grasp","target":"O","params":{},"deps":["a2"]},
      {"id":"a4","step":3,"robot":"fetcher","skill":"carry","target":"O","params":{"destination":"F"},"deps":["a3"]}],
      "levels":[["a1","a2"],["a3"],["a4"]]}"#;

    fn spec<'a>(plan: &'a str, schedule: &'a str) -> WorldSpec<'a> {
        WorldSpec { plan_json: plan, schedule, pickup_id: "P", final_id: "F", object_id: "O" }
    }

    fn ends(n: usize) -> Vec<f64> {
        (0..n).flat_map(|_| [5.0, 0.0, 5.0, 1.0, 2.0, 3.0, 2.0, 3.0, 5.0, 1.0]).collect()
    }

    #[test]
    fn snapshot_shape_is_checked() {
        let mut ex = Executor::new(&[spec(PAR, "parallel")], GateConfig::default(), &ends(1), 0.005).expect("ok");
        let e = ex.step(&[0.0; 22], [1, 1, 22]).unwrap_err().to_string();
        assert!(e.contains("expected shape (1, nsub >= 1, 23)") && e.contains("found shape (1, 1, 22)"), "{e}");
        let e = ex.step(&[0.0; 23], [1, 2, 23]).unwrap_err().to_string();
        assert!(e.contains("found shape (1, 2, 23) with 23 values"), "{e}");
    }

    #[test]
    fn bad_plans_report_every_violation() {
        let bad = PAR.replace("\"robot\":\"guider\",\"skill\":\"navigate\",\"target\":\"F\"", "\"robot\":\"guider\",\"skill\":\"navigate\",\"target\":\"X\"");
        let cyc = PAR.replace("\"deps\":[]}", "\"deps\":[\"a4\"]}");
        let err = Executor::new(
            &[spec(&bad, "parallel"), spec(&cyc, "parallel"), spec(PAR, "sequential"), spec("{", "parallel")],
            GateConfig::default(),
            &ends(4),
            0.005,
        )
        .unwrap_err();
        let rules: Vec<_> = err.violations().into_iter().map(|v| (v.rule, v.message)).collect();
        assert!(rules.iter().any(|(r, m)| r == "execute.target" && m.starts_with("world 0")), "{rules:?}");
        assert!(rules.iter().any(|(r, m)| r == "execute.deps" && m.starts_with("world 1")), "{rules:?}");
        assert!(rules.iter().any(|(r, m)| r == "execute.schedule" && m.starts_with("world 2")), "{rules:?}");
        assert!(rules.iter().any(|(r, m)| r == "execute.plan_json" && m.starts_with("world 3")), "{rules:?}");
    }

    #[test]
    fn missing_route_end_is_rejected() {
        let mut e = ends(1);
        e[3 * 2] = f64::NAN;
        let err = Executor::new(&[spec(PAR, "parallel")], GateConfig::default(), &e, 0.005).unwrap_err();
        assert!(err.violations().iter().any(|v| v.rule == "execute.route_end"), "{err}");
        let err = Executor::new(&[spec(PAR, "parallel")], GateConfig::default(), &e[..9], 0.005).unwrap_err();
        assert!(matches!(err, Error::Shape(_)));
    }

    #[test]
    fn plan_invalid_world_is_inactive_from_the_start() {
        let ex = Executor::new(&[spec("", "parallel")], GateConfig::default(), &ends(1), 0.005).expect("ok");
        assert!(ex.done());
        let r = &ex.results()[0];
        assert_eq!(r.first_failed_gate.as_deref(), Some("plan.invalid"));
        assert!(!r.success && r.makespan_s.is_none() && r.actions.is_empty());
        assert_eq!(ex.commands().mode, vec![Mode::Parked as i32; 2]);
    }

    #[test]
    fn parallel_branches_start_at_the_same_substep() {
        let mut ex = Executor::new(&[spec(PAR, "parallel")], GateConfig::default(), &ends(1), 0.005).expect("ok");
        let mut row = [0.0; NFIELD];
        row[field::OBJECT_QW] = 1.0;
        let c = ex.step(&row, [1, 1, NFIELD]).expect("step").clone();
        assert_eq!(c.mode, vec![Mode::Navigate as i32, Mode::Move as i32]);
        assert_eq!(c.route, vec![0, 3]);
        assert_eq!(c.active, vec![true]);
        let r = &ex.results()[0];
        assert_eq!(r.actions[0].start_s, Some(0.0));
        assert_eq!(r.actions[1].start_s, Some(0.0));
        assert_eq!(r.actions[2].state, ActionState::Pending);
    }

    /// A row with both robots at their route ends and progress 1 (as a stale snapshot would show).
    fn arrived_row(t: f64) -> [f64; NFIELD] {
        let mut row = [0.0; NFIELD];
        row[field::TIME_S] = t;
        row[field::ROOT_X[0]] = 5.0; // guider at route 0 end (5, 0)
        row[field::ROOT_X[1]] = 2.0; // fetcher at route 3 end (2, 3)
        row[field::ROOT_X[1] + 1] = 3.0;
        row[field::ROUTE_PROGRESS[0]] = 1.0;
        row[field::ROUTE_PROGRESS[1]] = 1.0;
        row[field::OBJECT_QW] = 1.0;
        row
    }

    #[test]
    fn predicates_wait_for_substeps_simulated_under_the_new_mode() {
        let mut ex = Executor::new(&[spec(PAR, "parallel")], GateConfig::default(), &ends(1), 0.005).expect("ok");
        // first snapshot: already "arrived", but it was not simulated under NAVIGATE/MOVE
        let snap: Vec<f64> = (0..4).flat_map(|k| arrived_row(k as f64 * 0.005)).collect();
        ex.step(&snap, [1, 4, NFIELD]).expect("step");
        let r = &ex.results()[0];
        assert_eq!(r.actions[0].state, ActionState::Running);
        assert_eq!(r.actions[1].state, ActionState::Running);
        // next snapshot: the first substep under the commands completes both, timestamped there
        let snap: Vec<f64> = (4..8).flat_map(|k| arrived_row(k as f64 * 0.005)).collect();
        let c = ex.step(&snap, [1, 4, NFIELD]).expect("step").clone();
        let r = &ex.results()[0];
        assert_eq!(r.actions[0].end_s, Some(0.020));
        assert_eq!(r.actions[1].end_s, Some(0.020));
        // grasp released at the same substep; guider done
        assert_eq!(r.actions[2].start_s, Some(0.020));
        assert_eq!(c.mode, vec![Mode::Done as i32, Mode::Stage as i32]);
        assert_eq!(c.route, vec![-1, -1]);
        assert!((c.mode_elapsed_s[1] - 0.015).abs() < 1e-12);
        // a time that does not advance is rejected without touching state
        let e = ex.step(&snap, [1, 4, NFIELD]).unwrap_err();
        assert!(matches!(e, Error::Shape(_)), "{e}");
    }

    #[test]
    fn episode_timeout_fails_without_makespan() {
        let cfg = GateConfig { episode_timeout_s: 0.05, ..GateConfig::default() };
        let mut ex = Executor::new(&[spec(PAR, "parallel")], cfg, &ends(1), 0.005).expect("ok");
        let mut k = 0;
        while !ex.done() {
            let mut row = [0.0; NFIELD];
            row[field::TIME_S] = k as f64 * 0.005;
            row[field::OBJECT_QW] = 1.0;
            ex.step(&row, [1, 1, NFIELD]).expect("step");
            k += 1;
            assert!(k < 100);
        }
        let r = &ex.results()[0];
        assert_eq!(r.first_failed_gate.as_deref(), Some("episode.timeout"));
        assert!(r.failed_action.is_none() && r.makespan_s.is_none() && !r.success);
        assert!((r.sim_time_s - 0.05).abs() < 1e-9);
        // interrupted actions stay running with no end time; the world is frozen
        assert_eq!(r.actions[0].state, ActionState::Running);
        assert!(r.actions[0].end_s.is_none());
        assert_eq!(ex.commands().mode, vec![Mode::Done as i32; 2]);
    }
}
