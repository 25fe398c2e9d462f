//! The validator of paper §4.1: checks a normalized plan against the scene registry, the
//! capability sets and the selected schedule, and reports **every** violation with a stable rule id.
//!
//! Rule ids (stable; tests and records refer to them):
//! - `inventory.count` — exactly four actions.
//! - `inventory.duplicate` — the same (robot, skill, target) appears more than once.
//! - `robot.unknown`, `skill.unknown` — assignee / skill not in the registry.
//! - `capability.skill` — the skill is not in the assignee's capability set.
//! - `target.unregistered` — target (or carry destination) not in the scene registry.
//! - `target.kind` — navigate/move need a station, grasp/carry need the task object.
//! - `carry.destination` — carry names `params.destination`, and it is the final station.
//! - `object.identity` — carry moves the object its robot grasped before.
//! - `schedule.structure` — the action set and steps of the selected schedule
//!   (parallel: step 1 {guider navigate final, fetcher move pickup}, step 2 fetcher grasp object,
//!   step 3 fetcher carry object→final; sequential: fetcher move final, move pickup, grasp, carry at
//!   steps 1..4).
//! - `schedule.step_order` — actions are listed in non-decreasing step order.
//! - `schedule.robot_conflict` — one robot has two actions at the same step (a robot runs one
//!   action at a time).
use std::collections::HashMap;

use serde::Serialize;
use serde_json::Value;

use crate::compile::compile;
use crate::error::Violation;
use crate::plan::{parse_plan, parse_plan_bytes, Action, ParsedPlan, Plan, Schedule};
use crate::registry::{Registry, StationKind, TargetRef};
use crate::Result;

/// Number of action records a plan instantiates (paper Eq. task_graph).
pub const EXPECTED_ACTIONS: usize = 4;

/// Role of a target in the mission, as the schedule templates name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Station(StationKind),
    Object,
}

impl Role {
    fn of(t: &TargetRef<'_>) -> Role {
        match t {
            TargetRef::Station(s) => Role::Station(s.kind),
            TargetRef::Object(_) => Role::Object,
        }
    }
    fn describe(self) -> &'static str {
        match self {
            Role::Station(StationKind::Pickup) => "the pickup station",
            Role::Station(StationKind::Final) => "the final station",
            Role::Object => "the task object",
        }
    }
}

/// One expected action of a schedule: (step, robot, skill, target role).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Slot {
    pub step: u32,
    pub robot: &'static str,
    pub skill: &'static str,
    pub role: Role,
}

/// The expected action structure of a schedule (paper Eqs. seq_plan / par_plan).
pub fn template(schedule: Schedule) -> [Slot; EXPECTED_ACTIONS] {
    use Role::*;
    use StationKind::*;
    let s = |step, robot, skill, role| Slot { step, robot, skill, role };
    match schedule {
        Schedule::Parallel => [
            s(1, "guider", "navigate", Station(Final)),
            s(1, "fetcher", "move", Station(Pickup)),
            s(2, "fetcher", "grasp", Object),
            s(3, "fetcher", "carry", Object),
        ],
        Schedule::Sequential => [
            s(1, "fetcher", "move", Station(Final)),
            s(2, "fetcher", "move", Station(Pickup)),
            s(3, "fetcher", "grasp", Object),
            s(4, "fetcher", "carry", Object),
        ],
    }
}

fn viol(out: &mut Vec<Violation>, rule: &str, msg: String) {
    out.push(Violation::new(rule, msg));
}

fn describe(a: &Action) -> String {
    format!("step {} {} {} {}", a.step, a.robot, a.skill, a.target)
}

/// Check a (normalized) plan; returns every violation, empty when the plan is admissible.
pub fn validate(plan: &Plan, reg: &Registry, schedule: Schedule) -> Vec<Violation> {
    let mut out = Vec::new();
    let acts = &plan.actions;

    if acts.len() != EXPECTED_ACTIONS {
        viol(
            &mut out,
            "inventory.count",
            format!("expected exactly {EXPECTED_ACTIONS} actions for the {schedule} schedule, found {}", acts.len()),
        );
    }
    let mut seen: HashMap<(&str, &str, &str), usize> = HashMap::new();
    for (i, a) in acts.iter().enumerate() {
        if let Some(first) = seen.insert((&a.robot, &a.skill, &a.target), i) {
            viol(
                &mut out,
                "inventory.duplicate",
                format!(
                    "actions[{i}] repeats actions[{first}] ({} {} {}); each action appears once",
                    a.robot, a.skill, a.target
                ),
            );
        }
    }

    // Per-action registry, capability and target checks.
    let mut roles: Vec<Option<Role>> = Vec::with_capacity(acts.len());
    for (i, a) in acts.iter().enumerate() {
        let at = format!("actions[{i}]");
        let robot = reg.robot(&a.robot);
        let skill = reg.skill(&a.skill);
        let target = reg.target(&a.target);
        roles.push(target.as_ref().map(Role::of));
        if robot.is_none() {
            let valid: Vec<&str> = reg.robots.iter().map(|r| r.id.as_str()).collect();
            viol(&mut out, "robot.unknown", format!("{at}.robot: {:?} is not a registered robot; registered: {}", a.robot, valid.join(", ")));
        }
        if skill.is_none() {
            let valid: Vec<&str> = reg.skills.iter().map(|s| s.id.as_str()).collect();
            viol(&mut out, "skill.unknown", format!("{at}.skill: {:?} is not a known skill; known: {}", a.skill, valid.join(", ")));
        }
        if let (Some(r), Some(s)) = (robot, skill) {
            if !reg.has_capability(r, &s.id) {
                viol(
                    &mut out,
                    "capability.skill",
                    format!("{at}: {} cannot {}; its capability set is {{{}}}", r.id, s.id, r.capabilities.join(", ")),
                );
            }
        }
        match &target {
            None => {
                let valid: Vec<&str> = reg
                    .stations
                    .iter()
                    .map(|s| s.id.as_str())
                    .chain(reg.objects.iter().map(|o| o.id.as_str()))
                    .collect();
                viol(
                    &mut out,
                    "target.unregistered",
                    format!("{at}.target: {:?} is not registered in scene {}; registered: {}", a.target, reg.scene, valid.join(", ")),
                );
            }
            Some(t) => {
                if let Some(s) = skill {
                    let wants_station = matches!(s.id.as_str(), "navigate" | "move");
                    let ok = if wants_station { t.station_kind().is_some() } else { t.station_kind().is_none() };
                    if !ok {
                        viol(
                            &mut out,
                            "target.kind",
                            format!(
                                "{at}: {} needs {}, found {} ({})",
                                s.id,
                                if wants_station { "a station" } else { "the task object" },
                                t.id(),
                                t.kind_str()
                            ),
                        );
                    }
                }
            }
        }
        if skill.map(|s| s.id.as_str()) == Some("carry") {
            check_carry(a, i, acts, reg, &mut out);
        }
    }

    check_structure(acts, &roles, schedule, &mut out);
    out
}

fn check_carry(a: &Action, i: usize, acts: &[Action], reg: &Registry, out: &mut Vec<Violation>) {
    let at = format!("actions[{i}]");
    let fin = &reg.station(StationKind::Final).id;
    match a.params.get("destination") {
        None => viol(out, "carry.destination", format!("{at}: carry must name params.destination (expected {fin})")),
        Some(Value::String(d)) => match reg.target(d) {
            None => {
                viol(out, "target.unregistered", format!("{at}.params.destination: {d:?} is not registered in scene {}", reg.scene));
                viol(out, "carry.destination", format!("{at}: carry must deliver to the final station {fin}, found {d:?}"));
            }
            Some(t) if t.station_kind() != Some(StationKind::Final) => viol(
                out,
                "carry.destination",
                format!("{at}: carry must deliver to the final station {fin}, found {} ({})", t.id(), t.kind_str()),
            ),
            Some(_) => {}
        },
        Some(other) => viol(out, "carry.destination", format!("{at}.params.destination must be a station name string, found {other}")),
    }
    // The object carried must be the object this robot grasped last before this step.
    let grasp = acts
        .iter()
        .filter(|g| g.robot == a.robot && g.step < a.step && reg.skill(&g.skill).is_some_and(|s| s.id == "grasp"))
        .max_by_key(|g| g.step);
    match grasp {
        None => viol(
            out,
            "object.identity",
            format!("{at}: {} carries {} but grasps nothing before step {}", a.robot, a.target, a.step),
        ),
        Some(g) if g.target != a.target => viol(
            out,
            "object.identity",
            format!("{at}: {} carries {:?} but grasped {:?}; carry keeps the grasped object", a.robot, a.target, g.target),
        ),
        Some(_) => {}
    }
}

fn check_structure(acts: &[Action], roles: &[Option<Role>], schedule: Schedule, out: &mut Vec<Violation>) {
    for (i, w) in acts.windows(2).enumerate() {
        if w[1].step < w[0].step {
            viol(
                out,
                "schedule.step_order",
                format!("actions[{}] (step {}) is listed after actions[{i}] (step {}); list actions in step order", i + 1, w[1].step, w[0].step),
            );
        }
    }
    let mut by_robot_step: HashMap<(&str, u32), usize> = HashMap::new();
    for (i, a) in acts.iter().enumerate() {
        if let Some(first) = by_robot_step.insert((&a.robot, a.step), i) {
            viol(
                out,
                "schedule.robot_conflict",
                format!("actions[{first}] and actions[{i}] both give {} an action at step {}; a robot runs one action at a time", a.robot, a.step),
            );
        }
    }
    // Match every expected slot to one action by (robot, skill, target role), then compare steps.
    let slots = template(schedule);
    let mut used = vec![false; acts.len()];
    for slot in &slots {
        let found = acts.iter().enumerate().position(|(j, a)| {
            !used[j] && a.robot == slot.robot && a.skill == slot.skill && roles[j] == Some(slot.role)
        });
        match found {
            None => viol(
                out,
                "schedule.structure",
                format!(
                    "the {schedule} schedule needs step {} {} {} → {}; no such action",
                    slot.step, slot.robot, slot.skill, slot.role.describe()
                ),
            ),
            Some(j) => {
                used[j] = true;
                if acts[j].step != slot.step {
                    viol(
                        out,
                        "schedule.structure",
                        format!(
                            "actions[{j}] ({} {}) must be at step {} in the {schedule} schedule, found step {}",
                            slot.robot, slot.skill, slot.step, acts[j].step
                        ),
                    );
                }
            }
        }
    }
    for (j, a) in acts.iter().enumerate() {
        if !used[j] {
            viol(out, "schedule.structure", format!("actions[{j}] ({}) is not part of the {schedule} schedule", describe(a)));
        }
    }
}

/// The result of checking raw plan text: what `validate_plan` returns and the CLI prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    pub accepted: bool,
    /// The normalized plan when it parsed (also for rejected plans); `None` on a parse error.
    pub plan: Option<Plan>,
    pub errors: Vec<Violation>,
    pub notes: Vec<String>,
    /// Nominal dependency levels (action ids) of an accepted plan.
    pub levels: Option<Vec<Vec<String>>>,
}

fn finish(parsed: Result<ParsedPlan>, reg: &Registry, schedule: Schedule) -> Outcome {
    match parsed {
        Err(e) => Outcome { accepted: false, plan: None, errors: e.violations(), notes: Vec::new(), levels: None },
        Ok(p) => {
            let errors = validate(&p.plan, reg, schedule);
            let levels = if errors.is_empty() { compile(&p.plan, schedule).ok().map(|c| c.levels) } else { None };
            Outcome { accepted: errors.is_empty() && levels.is_some(), plan: Some(p.plan), errors, notes: p.notes, levels }
        }
    }
}

/// Parse, normalize and validate raw text. Never fails for a bad plan (only for a bad scene).
pub fn check_text(text: &str, reg: &Registry, schedule: Schedule) -> Outcome {
    finish(parse_plan(text, reg), reg, schedule)
}

/// [`check_text`] over raw bytes (invalid UTF-8 is a `parse.encoding` error in the outcome).
pub fn check_bytes(data: &[u8], reg: &Registry, schedule: Schedule) -> Outcome {
    finish(parse_plan_bytes(data, reg), reg, schedule)
}

/// `validate_plan(text, scene, schedule)` of the Python API.
pub fn validate_plan_json(text: &str, scene: &str, schedule: &str) -> Result<String> {
    let reg = Registry::get(scene)?;
    let out = check_text(text, reg, schedule.parse()?);
    Ok(serde_json::to_string(&out).expect("an Outcome always serializes"))
}

/// Invariants checked on arbitrary input by the fuzz target (`core/fuzz`) and the stable
/// randomized test (`core/tests/plan_fuzz_smoke.rs`). Panics on a broken invariant.
pub fn fuzz_check_one(data: &[u8]) {
    let _ = crate::plan::parse_json_bytes(data);
    for scene in crate::registry::SCENES {
        let reg = Registry::get(scene).expect("embedded registries load");
        for schedule in Schedule::ALL {
            let out = check_bytes(data, reg, schedule);
            assert_eq!(out.accepted, out.errors.is_empty(), "accepted iff no errors: {out:?}");
            if out.accepted {
                let plan = out.plan.as_ref().expect("an accepted outcome has a plan");
                let levels = out.levels.as_ref().expect("an accepted outcome has levels");
                assert_eq!(
                    levels.iter().map(Vec::len).collect::<Vec<_>>(),
                    crate::compile::nominal_level_sizes(schedule),
                    "levels of an accepted plan"
                );
                // Normalization is idempotent: the normalized plan is accepted as it stands.
                let again = check_text(&plan.to_json(), reg, schedule);
                assert!(again.accepted && again.plan.as_ref() == Some(plan), "re-validation: {again:?}");
                crate::compile::compile_plan_json(&plan.to_json(), schedule.as_str()).expect("accepted plans compile");
            }
            for e in &out.errors {
                assert!(!e.rule.is_empty() && !e.message.is_empty(), "every error has a rule and a message");
            }
        }
    }
}
