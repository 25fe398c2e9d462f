//! The validator mutation test of paper §5.2: from one valid control per schedule (the scripted
//! Home plans), 32 single-edit mutants — 10 action inventory, 8 schedule structure, 8 registered
//! target, 4 capability assignment, 2 carried-object identity. Each mutant removes or duplicates
//! one action (inventory) or changes exactly one field, leaving every other field unchanged. Every
//! mutant goes through the same text → parse → normalize → validate path as a model response; the
//! kill matrix records which rule ids fired for each.
//!
//! The repair class (`repair`): repair answers for three mission states (a failed grasp under
//! each schedule, a timed-out move), each a valid control and single-edit mutants with the rule
//! id each must fire (`repair.*`, or a plan rule on the effective plan).
use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::{json, Value};

use crate::compile::compile;
use crate::error::Violation;
use crate::plan::{scripted_plan, Schedule};
use crate::record::ActionState;
use crate::repair::{check_repair, ActionStatus, RepairState};
use crate::registry::Registry;
use crate::validate::check_text;
use crate::Result;

/// Scene of the controls.
pub const CONTROL_SCENE: &str = "home";

/// Mutant categories with the paper's counts.
pub const CATEGORIES: [(&str, usize); 5] =
    [("inventory", 10), ("structure", 8), ("target", 8), ("capability", 4), ("identity", 2)];

/// One single edit of a control plan (`idx` indexes `actions`).
#[derive(Debug, Clone, PartialEq)]
pub enum Edit {
    Remove(usize),
    Duplicate(usize),
    /// Replace one field: `step`, `robot`, `skill`, `target` or `params.destination`.
    Set(usize, &'static str, Value),
}

impl Edit {
    pub fn apply(&self, control: &Value) -> Value {
        let mut out = control.clone();
        let acts = out["actions"].as_array_mut().expect("control has an actions array");
        match self {
            Edit::Remove(i) => {
                acts.remove(*i);
            }
            Edit::Duplicate(i) => {
                let a = acts[*i].clone();
                acts.insert(*i + 1, a);
            }
            Edit::Set(i, field, val) => match field.split_once('.') {
                Some((outer, inner)) => acts[*i][outer][inner] = val.clone(),
                None => acts[*i][*field] = val.clone(),
            },
        }
        out
    }

    pub fn describe(&self, control: &Value) -> String {
        let a = |i: usize| {
            let x = &control["actions"][i];
            format!("{} {} {}", x["robot"].as_str().unwrap_or("?"), x["skill"].as_str().unwrap_or("?"), x["target"].as_str().unwrap_or("?"))
        };
        match self {
            Edit::Remove(i) => format!("remove actions[{i}] ({})", a(*i)),
            Edit::Duplicate(i) => format!("duplicate actions[{i}] ({})", a(*i)),
            Edit::Set(i, field, val) => {
                let old = match field.split_once('.') {
                    Some((o, n)) => &control["actions"][*i][o][n],
                    None => &control["actions"][*i][*field],
                };
                format!("actions[{i}].{field}: {old} -> {val}")
            }
        }
    }
}

/// A mutant definition: category, schedule of its control, the edit.
#[derive(Debug, Clone)]
pub struct MutantSpec {
    pub category: &'static str,
    pub schedule: Schedule,
    pub edit: Edit,
}

/// The 32 mutants. Control action order — parallel: 0 guider navigate final, 1 fetcher move
/// pickup, 2 fetcher grasp object, 3 fetcher carry object; sequential: 0 move final, 1 move
/// pickup, 2 grasp, 3 carry. Replacement names are deliberately not aliases of anything.
pub fn mutant_specs() -> Vec<MutantSpec> {
    use Edit::*;
    use Schedule::*;
    let m = |category, schedule, edit| MutantSpec { category, schedule, edit };
    let mut v = Vec::new();
    // Action inventory (10): every action removed once, one action duplicated per schedule.
    for s in [Parallel, Sequential] {
        for i in 0..4 {
            v.push(m("inventory", s, Remove(i)));
        }
    }
    v.push(m("inventory", Parallel, Duplicate(2)));
    v.push(m("inventory", Sequential, Duplicate(0)));
    // Schedule structure (8): one step index moved per action.
    v.push(m("structure", Parallel, Set(0, "step", json!(2))));
    v.push(m("structure", Parallel, Set(1, "step", json!(2))));
    v.push(m("structure", Parallel, Set(2, "step", json!(1))));
    v.push(m("structure", Parallel, Set(3, "step", json!(2))));
    v.push(m("structure", Sequential, Set(0, "step", json!(2))));
    v.push(m("structure", Sequential, Set(1, "step", json!(1))));
    v.push(m("structure", Sequential, Set(2, "step", json!(4))));
    v.push(m("structure", Sequential, Set(3, "step", json!(5))));
    // Registered target (8): unregistered names and registered targets of the wrong kind.
    v.push(m("target", Parallel, Set(0, "target", json!("bedroom"))));
    v.push(m("target", Parallel, Set(1, "target", json!("pantry"))));
    v.push(m("target", Parallel, Set(2, "target", json!("kitchen_counter"))));
    v.push(m("target", Parallel, Set(3, "params.destination", json!("kitchen_counter"))));
    v.push(m("target", Sequential, Set(0, "target", json!("garage"))));
    v.push(m("target", Sequential, Set(1, "target", json!("handled_cup"))));
    v.push(m("target", Sequential, Set(2, "target", json!("sofa_seat"))));
    v.push(m("target", Sequential, Set(3, "params.destination", json!("front_door"))));
    // Capability assignment (4): an action handed to a robot that lacks the skill.
    v.push(m("capability", Parallel, Set(0, "robot", json!("fetcher"))));
    v.push(m("capability", Parallel, Set(2, "robot", json!("guider"))));
    v.push(m("capability", Sequential, Set(1, "robot", json!("guider"))));
    v.push(m("capability", Sequential, Set(3, "robot", json!("guider"))));
    // Carried-object identity (2): carry names another thing than the grasped object.
    v.push(m("identity", Parallel, Set(3, "target", json!("water_bottle"))));
    v.push(m("identity", Sequential, Set(3, "target", json!("kitchen_counter"))));
    v
}

#[derive(Debug, Clone, Serialize)]
pub struct ControlResult {
    pub schedule: Schedule,
    pub accepted: bool,
    pub errors: Vec<Violation>,
}

#[derive(Debug, Clone, Serialize)]
pub struct MutantResult {
    pub id: String,
    pub category: String,
    pub schedule: Schedule,
    pub edit: String,
    pub rejected: bool,
    /// Distinct rule ids that fired, in order of first report (the kill-matrix row).
    pub rules: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CategoryCount {
    pub total: usize,
    pub rejected: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub controls_accepted: usize,
    pub mutants: usize,
    pub rejected: usize,
    pub by_category: BTreeMap<String, CategoryCount>,
}

#[derive(Debug, Clone, Serialize)]
pub struct MutationReport {
    pub controls: Vec<ControlResult>,
    pub mutants: Vec<MutantResult>,
    pub summary: Summary,
    /// The repair class (`--replan`): repair answers checked against a mission state.
    pub repair: RepairReport,
}

impl MutationReport {
    /// Both controls accepted, every mutant rejected, and every repair mutant rejected with its
    /// expected rule id.
    pub fn passed(&self) -> bool {
        self.summary.controls_accepted == self.controls.len()
            && self.summary.rejected == self.summary.mutants
            && self.repair.controls.iter().all(|c| c.accepted)
            && self.repair.mutants.iter().all(|m| m.killed)
    }
}

/// One repair mutant: a single edit of a valid repair answer for a mission state, and the rule
/// id that must reject it.
#[derive(Debug, Clone, Serialize)]
pub struct RepairMutantResult {
    pub id: String,
    pub state: &'static str,
    pub edit: String,
    pub expected_rule: &'static str,
    pub rejected: bool,
    /// Rejected, with the expected rule among the rules that fired.
    pub killed: bool,
    pub rules: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RepairControlResult {
    pub state: &'static str,
    pub accepted: bool,
    pub errors: Vec<Violation>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RepairReport {
    pub controls: Vec<RepairControlResult>,
    pub mutants: Vec<RepairMutantResult>,
}

/// The mission states of the repair class (home scene): each a schedule, the compiled scripted
/// plan's action states (in plan order) and a valid repair answer (the control).
fn repair_states() -> Vec<(&'static str, Schedule, [ActionState; 4])> {
    use ActionState::*;
    vec![
        // parallel: guider still navigating, fetcher moved, its grasp failed
        ("parallel-grasp-failed", Schedule::Parallel, [Running, Succeeded, Failed, Pending]),
        // sequential: both moves done, the grasp failed
        ("sequential-grasp-failed", Schedule::Sequential, [Succeeded, Succeeded, Failed, Pending]),
        // sequential: the move to the pickup station timed out
        ("sequential-move-failed", Schedule::Sequential, [Succeeded, Failed, Pending, Pending]),
    ]
}

/// Run the repair class: per state its control (the failed and pending actions again, which is
/// accepted where the failed skill allows a retry) and its mutants with their expected rule ids.
pub fn repair_mutation_test(reg: &Registry) -> Result<RepairReport> {
    let mut controls = Vec::new();
    let mut mutants = Vec::new();
    for (name, schedule, states) in repair_states() {
        let plan = scripted_plan(reg, schedule);
        let compiled = compile(&plan, schedule)?;
        let state = RepairState {
            attempt: 1,
            actions: compiled.actions.iter().zip(states).map(|(a, s)| ActionStatus { id: a.id.clone(), state: s }).collect(),
        };
        let rest: Vec<Value> = plan
            .actions
            .iter()
            .zip(states)
            .filter(|(_, s)| matches!(s, ActionState::Failed | ActionState::Pending))
            .map(|(a, _)| serde_json::to_value(a).expect("an Action always converts"))
            .collect();
        let answer = json!({ "actions": rest });
        let check = |v: &Value| check_repair(&v.to_string(), &compiled, &state, reg, schedule);
        let all: Vec<Value> = plan.actions.iter().map(|a| serde_json::to_value(a).expect("an Action always converts")).collect();
        let edits: Vec<(&'static str, String, Value)> = match name {
            "parallel-grasp-failed" => vec![
                ("repair.repeats_done", "add the succeeded fetcher move".into(), with_first(&answer, &all[1])),
                ("repair.running", "add the running guider navigate".into(), with_first(&answer, &all[0])),
                ("repair.not_from_state", "drop the grasp (carry without holding)".into(), without(&answer, 0)),
                ("target.unregistered", "grasp target -> pantry".into(), set(&answer, 0, "target", json!("pantry"))),
                ("capability.skill", "grasp robot -> guider".into(), set(&answer, 0, "robot", json!("guider"))),
                ("carry.destination", "carry destination -> kitchen_counter".into(), set_param(&answer, 1, json!("kitchen_counter"))),
            ],
            "sequential-grasp-failed" => vec![
                ("schedule.structure", "grasp step 3 -> 2".into(), set(&answer, 0, "step", json!(2))),
                ("inventory.count", "drop the carry".into(), without(&answer, 1)),
            ],
            _ => vec![("repair.retry_not_allowed", "retry the timed-out move".into(), answer.clone())],
        };
        let o = check(&answer);
        let retry_ok = name != "sequential-move-failed";
        if retry_ok {
            controls.push(RepairControlResult { state: name, accepted: o.accepted && o.decision == "repair", errors: o.errors });
        }
        for (k, (rule, edit, v)) in edits.into_iter().enumerate() {
            let o = check(&v);
            let rules = distinct_rules(&o.errors);
            mutants.push(RepairMutantResult {
                id: format!("repair-{name}-{:02}", k + 1),
                state: name,
                edit,
                expected_rule: rule,
                rejected: !o.accepted,
                killed: !o.accepted && rules.iter().any(|r| r == rule),
                rules,
            });
        }
    }
    Ok(RepairReport { controls, mutants })
}

fn with_first(answer: &Value, action: &Value) -> Value {
    let mut v = answer.clone();
    v["actions"].as_array_mut().expect("an answer has actions").insert(0, action.clone());
    v
}

fn without(answer: &Value, i: usize) -> Value {
    let mut v = answer.clone();
    v["actions"].as_array_mut().expect("an answer has actions").remove(i);
    v
}

fn set(answer: &Value, i: usize, field: &str, val: Value) -> Value {
    let mut v = answer.clone();
    v["actions"][i][field] = val;
    v
}

fn set_param(answer: &Value, i: usize, val: Value) -> Value {
    let mut v = answer.clone();
    v["actions"][i]["params"]["destination"] = val;
    v
}

fn distinct_rules(errors: &[Violation]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for e in errors {
        if !out.contains(&e.rule) {
            out.push(e.rule.clone());
        }
    }
    out
}

/// Run the controls and all mutants through the full text → validate path.
pub fn mutation_test() -> Result<MutationReport> {
    let reg = Registry::get(CONTROL_SCENE)?;
    let control_of = |s: Schedule| -> Value {
        serde_json::to_value(scripted_plan(reg, s)).expect("a Plan always converts to a Value")
    };
    let controls: Vec<ControlResult> = [Schedule::Sequential, Schedule::Parallel]
        .into_iter()
        .map(|s| {
            let o = check_text(&control_of(s).to_string(), reg, s);
            ControlResult { schedule: s, accepted: o.accepted, errors: o.errors }
        })
        .collect();
    let mut per_cat: BTreeMap<&str, usize> = BTreeMap::new();
    let mut mutants = Vec::new();
    for spec in mutant_specs() {
        let control = control_of(spec.schedule);
        let n = per_cat.entry(spec.category).or_insert(0);
        *n += 1;
        let text = spec.edit.apply(&control).to_string();
        let o = check_text(&text, reg, spec.schedule);
        mutants.push(MutantResult {
            id: format!("{}-{}-{:02}", spec.schedule, spec.category, n),
            category: spec.category.to_owned(),
            schedule: spec.schedule,
            edit: spec.edit.describe(&control),
            rejected: !o.accepted,
            rules: distinct_rules(&o.errors),
        });
    }
    let mut by_category = BTreeMap::new();
    for (cat, _) in CATEGORIES {
        let ms: Vec<&MutantResult> = mutants.iter().filter(|m| m.category == cat).collect();
        by_category.insert(
            cat.to_owned(),
            CategoryCount { total: ms.len(), rejected: ms.iter().filter(|m| m.rejected).count() },
        );
    }
    let summary = Summary {
        controls_accepted: controls.iter().filter(|c| c.accepted).count(),
        mutants: mutants.len(),
        rejected: mutants.iter().filter(|m| m.rejected).count(),
        by_category,
    };
    let repair = repair_mutation_test(reg)?;
    Ok(MutationReport { controls, mutants, summary, repair })
}

/// `mutation_test()` of the Python API.
pub fn mutation_test_json() -> Result<String> {
    Ok(serde_json::to_string(&mutation_test()?).expect("a MutationReport always serializes"))
}
