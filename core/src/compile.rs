//! The plan compiler: a validated plan becomes a task graph `G = (V, E)` with stable action ids
//! and nominal dependency levels.
//!
//! - Action ids are `a{n}-{robot}-{skill}`, `n` the 1-based position after a stable sort by step
//!   (e.g. `a1-guider-navigate`), so the same plan always gets the same ids.
//! - Levels group actions by step (parallel 2-1-1, sequential 1-1-1-1). They describe the
//!   structure only: there are no global barriers.
//! - Edges exist only along a branch: each action depends on the previous action of the same
//!   robot. A robot's branch never waits on another robot, so guider arrival never delays fetcher
//!   manipulation. Nothing here assumes two robots.
use std::collections::{BTreeMap, HashMap};

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::error::{Error, Result, Violation};
use crate::plan::{extract_object, plan_from_value, Plan, Schedule};

/// One vertex of the task graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompiledAction {
    pub id: String,
    pub step: u32,
    pub robot: String,
    pub skill: String,
    pub target: String,
    pub params: Map<String, Value>,
    /// Ids of the actions that must succeed before this one starts.
    pub deps: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompiledPlan {
    pub actions: Vec<CompiledAction>,
    pub levels: Vec<Vec<String>>,
}

/// Nominal level sizes of a schedule.
pub fn nominal_level_sizes(schedule: Schedule) -> &'static [usize] {
    match schedule {
        Schedule::Parallel => &[2, 1, 1],
        Schedule::Sequential => &[1, 1, 1, 1],
    }
}

/// Build the DAG of a plan and check its levels against the schedule's nominal shape.
pub fn compile(plan: &Plan, schedule: Schedule) -> Result<CompiledPlan> {
    let mut order: Vec<usize> = (0..plan.actions.len()).collect();
    order.sort_by_key(|&i| plan.actions[i].step); // stable: ties keep list order
    let mut last_of_robot: HashMap<&str, String> = HashMap::new();
    let mut levels: BTreeMap<u32, Vec<String>> = BTreeMap::new();
    let mut actions = Vec::with_capacity(order.len());
    for (n, &i) in order.iter().enumerate() {
        let a = &plan.actions[i];
        let id = format!("a{}-{}-{}", n + 1, a.robot, a.skill);
        let deps = last_of_robot.insert(&a.robot, id.clone()).into_iter().collect();
        levels.entry(a.step).or_default().push(id.clone());
        actions.push(CompiledAction {
            id,
            step: a.step,
            robot: a.robot.clone(),
            skill: a.skill.clone(),
            target: a.target.clone(),
            params: a.params.clone(),
            deps,
        });
    }
    let levels: Vec<Vec<String>> = levels.into_values().collect();
    let sizes: Vec<usize> = levels.iter().map(Vec::len).collect();
    let nominal = nominal_level_sizes(schedule);
    if sizes != nominal {
        return Err(Error::Validation(vec![Violation::new(
            "schedule.structure",
            format!("the {schedule} schedule has nominal level sizes {nominal:?}, this plan has {sizes:?}"),
        )]));
    }
    Ok(CompiledPlan { actions, levels })
}

/// `compile_plan(normalized_plan_json, schedule)` of the Python API. The input must be a plan in
/// the plan format (normally `validate_plan(...)["plan"]`); it is schema-checked again here.
pub fn compile_plan_json(plan_json: &str, schedule: &str) -> Result<String> {
    let schedule: Schedule = schedule.parse()?;
    let doc = extract_object(plan_json)?;
    let plan = plan_from_value(&doc.doc)?;
    let c = compile(&plan, schedule)?;
    serde_json::to_string(&c).map_err(|e| Error::Record(e.to_string()))
}
