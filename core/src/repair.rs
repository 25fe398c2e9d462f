//! Repair validation (`--replan K`): a planner's answer to a repair request is a plan of the
//! actions still to run, checked against the mission state and compiled with the kept actions.
//!
//! The answer goes through the same text → parse → normalize path as a plan. An answer with no
//! actions (`{"actions": []}`) gives up. Otherwise the *effective plan* is the current plan's
//! succeeded and running actions (kept, with their ids) followed by the answer's actions, and it
//! must pass every rule of [`crate::validate::validate`] for the episode's schedule (inventory,
//! capability, targets, schedule structure) — the same inventory and capability rules — plus the
//! repair rules (stable ids):
//! - `repair.repeats_done` — an action repeats a succeeded one (same robot, skill, target).
//! - `repair.running` — an action repeats one that is still running.
//! - `repair.retry_not_allowed` — an action repeats a failed one whose skill allows no retry
//!   (the registry's `retry`; grasp only).
//! - `repair.not_from_state` — a robot's first repair action cannot start from that robot's
//!   current state: a grasp needs the fetcher at the pickup station with nothing held, a carry
//!   needs the object held.
//!
//! The effective plan is compiled as any plan; its actions keep the ids of the kept actions, and a
//! new action's id is its compiled id with `-r{attempt}` appended, so ids stay unique across
//! repairs. The executor (`execute::Executor::apply_repair`) loads the compiled effective plan.
use std::collections::HashMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::compile::{compile, CompiledPlan};
use crate::error::{Error, Result, Violation};
use crate::plan::{parse_plan, Action, Plan, Schedule};
use crate::record::ActionState;
use crate::registry::{Registry, StationKind};
use crate::validate::validate;

/// What the state of a mission says about one action of the current plan.
#[derive(Debug, Clone, Deserialize)]
pub struct ActionStatus {
    pub id: String,
    pub state: ActionState,
}

/// The part of an executor feedback event the validator reads.
#[derive(Debug, Clone, Deserialize)]
pub struct RepairState {
    pub attempt: u32,
    pub actions: Vec<ActionStatus>,
}

/// The outcome of a repair answer.
#[derive(Debug, Clone, Serialize)]
pub struct RepairOutcome {
    /// `"repair"` (a plan was given) or `"give_up"` (no actions).
    pub decision: &'static str,
    pub accepted: bool,
    pub errors: Vec<Violation>,
    /// The answer's normalized actions (null when it did not parse).
    pub plan: Option<Plan>,
    /// The effective plan (kept + repair), normalized; null unless the answer parsed.
    pub effective: Option<Plan>,
    /// The compiled effective plan with the kept ids (null unless accepted).
    pub compiled: Option<CompiledPlan>,
    pub notes: Vec<String>,
}

fn viol(out: &mut Vec<Violation>, rule: &str, msg: String) {
    out.push(Violation::new(rule, msg));
}

fn same(a: &Action, robot: &str, skill: &str, target: &str) -> bool {
    a.robot == robot && a.skill == skill && a.target == target
}

/// Check a repair answer `text` against the current compiled plan and the mission state.
pub fn check_repair(text: &str, current: &CompiledPlan, state: &RepairState, reg: &Registry, schedule: Schedule) -> RepairOutcome {
    let parsed = match parse_plan(text, reg) {
        Ok(p) => p,
        Err(e) => {
            return RepairOutcome { decision: "repair", accepted: false, errors: e.violations(), plan: None, effective: None, compiled: None, notes: Vec::new() }
        }
    };
    let repair = parsed.plan;
    if repair.actions.is_empty() {
        return RepairOutcome { decision: "give_up", accepted: true, errors: Vec::new(), plan: Some(repair), effective: None, compiled: None, notes: parsed.notes };
    }
    let states: HashMap<&str, ActionState> = state.actions.iter().map(|a| (a.id.as_str(), a.state)).collect();
    let state_of = |id: &str| states.get(id).copied().unwrap_or(ActionState::Pending);
    let mut errors = Vec::new();
    for (i, a) in repair.actions.iter().enumerate() {
        for c in current.actions.iter().filter(|c| same(a, &c.robot, &c.skill, &c.target)) {
            match state_of(&c.id) {
                ActionState::Succeeded => viol(&mut errors, "repair.repeats_done", format!("actions[{i}] ({} {} {}) repeats {}, which succeeded", a.robot, a.skill, a.target, c.id)),
                ActionState::Running => viol(&mut errors, "repair.running", format!("actions[{i}] ({} {} {}) repeats {}, which is still running", a.robot, a.skill, a.target, c.id)),
                ActionState::Failed if !reg.skill(&a.skill).is_some_and(|s| s.retry) => viol(
                    &mut errors,
                    "repair.retry_not_allowed",
                    format!("actions[{i}] ({} {} {}) repeats {}, which failed, and {} allows no retry", a.robot, a.skill, a.target, c.id, a.skill),
                ),
                _ => {}
            }
        }
    }
    // each robot's state after its done and running actions
    for robot in reg.robots.iter().map(|r| r.id.as_str()) {
        let Some((i, first)) = repair.actions.iter().enumerate().filter(|(_, a)| a.robot == robot).min_by_key(|(_, a)| a.step) else {
            continue;
        };
        let mut at_pickup = false;
        let mut holding = false;
        let mut done: Vec<_> = current.actions.iter().filter(|c| c.robot == robot && matches!(state_of(&c.id), ActionState::Succeeded | ActionState::Running)).collect();
        done.sort_by_key(|c| c.step);
        for c in done {
            match c.skill.as_str() {
                "navigate" | "move" => at_pickup = reg.target(&c.target).and_then(|t| t.station_kind()) == Some(StationKind::Pickup),
                "grasp" => holding = true,
                "carry" => {
                    holding = false;
                    at_pickup = false;
                }
                _ => {}
            }
        }
        let problem = match first.skill.as_str() {
            "grasp" if !at_pickup => Some("a grasp needs the fetcher at the pickup station"),
            "grasp" if holding => Some("a grasp needs an empty gripper, but the object is held"),
            "carry" if !holding => Some("a carry needs the object held, but no grasp succeeded"),
            _ => None,
        };
        if let Some(p) = problem {
            viol(&mut errors, "repair.not_from_state", format!("actions[{i}] ({} {} {}): {p}", first.robot, first.skill, first.target));
        }
    }
    let kept: Vec<_> = current.actions.iter().filter(|c| matches!(state_of(&c.id), ActionState::Succeeded | ActionState::Running)).collect();
    let mut acts: Vec<Action> = kept
        .iter()
        .map(|c| Action { step: c.step, robot: c.robot.clone(), skill: c.skill.clone(), target: c.target.clone(), params: c.params.clone() })
        .chain(repair.actions.iter().cloned())
        .collect();
    acts.sort_by_key(|a| a.step); // stable: kept actions first within a step
    let effective = Plan { actions: acts };
    errors.extend(validate(&effective, reg, schedule));
    let compiled = if errors.is_empty() {
        match compile(&effective, schedule) {
            Ok(c) => Some(with_kept_ids(c, &kept, state.attempt)),
            Err(e) => {
                errors.extend(e.violations());
                None
            }
        }
    } else {
        None
    };
    RepairOutcome { decision: "repair", accepted: errors.is_empty(), errors, plan: Some(repair), effective: Some(effective), compiled, notes: parsed.notes }
}

/// Kept actions get their ids back; new ones get `-r{attempt}` appended; deps and levels follow.
fn with_kept_ids(mut c: CompiledPlan, kept: &[&crate::compile::CompiledAction], attempt: u32) -> CompiledPlan {
    let mut rename: HashMap<String, String> = HashMap::new();
    for a in &c.actions {
        let new = match kept.iter().find(|k| k.robot == a.robot && k.skill == a.skill && k.target == a.target && k.step == a.step) {
            Some(k) => k.id.clone(),
            None => format!("{}-r{attempt}", a.id),
        };
        rename.insert(a.id.clone(), new);
    }
    let map = |id: &String| rename.get(id).cloned().unwrap_or_else(|| id.clone());
    for a in &mut c.actions {
        a.id = map(&a.id);
        a.deps = a.deps.iter().map(map).collect();
    }
    for l in &mut c.levels {
        *l = l.iter().map(map).collect();
    }
    c
}

/// `validate_repair(text, current_compiled_json, feedback_json, scene, schedule)` of the Python
/// API: the [`RepairOutcome`] as JSON.
pub fn validate_repair_json(text: &str, current_json: &str, feedback_json: &str, scene: &str, schedule: &str) -> Result<String> {
    let reg = Registry::get(scene)?;
    let schedule: Schedule = schedule.parse()?;
    let current: CompiledPlan =
        serde_json::from_str(current_json).map_err(|e| Error::Config(format!("current plan: expected a compiled plan, found {e}")))?;
    let state: RepairState =
        serde_json::from_str(feedback_json).map_err(|e| Error::Config(format!("feedback: expected an executor feedback event, found {e}")))?;
    let out = check_repair(text, &current, &state, reg, schedule);
    serde_json::to_string(&out).map_err(|e| Error::Record(e.to_string()))
}

/// A value's JSON text (the mutation test builds repair answers from values).
pub fn answer_text(v: &Value) -> String {
    v.to_string()
}
