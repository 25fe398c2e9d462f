//! Compiler: stable ids, nominal levels, same-branch edges only, N robots.
// Tests: a failed unwrap is the failure report.
#![allow(clippy::unwrap_used)]
use guidefetch_core::compile::{compile, compile_plan_json, CompiledPlan};
use guidefetch_core::plan::{scripted_plan, Action, Plan, Schedule};
use guidefetch_core::registry::Registry;
use guidefetch_core::Error;

fn compiled(s: Schedule) -> CompiledPlan {
    compile(&scripted_plan(Registry::get("home").unwrap(), s), s).unwrap()
}

fn deps<'a>(c: &'a CompiledPlan, id: &str) -> &'a [String] {
    &c.actions.iter().find(|a| a.id == id).unwrap_or_else(|| panic!("no action {id}")).deps
}

#[test]
fn parallel_ids_levels_edges() {
    let c = compiled(Schedule::Parallel);
    let ids: Vec<&str> = c.actions.iter().map(|a| a.id.as_str()).collect();
    assert_eq!(ids, ["a1-guider-navigate", "a2-fetcher-move", "a3-fetcher-grasp", "a4-fetcher-carry"]);
    assert_eq!(c.levels, vec![vec!["a1-guider-navigate".to_string(), "a2-fetcher-move".into()], vec!["a3-fetcher-grasp".into()], vec!["a4-fetcher-carry".into()]]);
    assert!(deps(&c, "a1-guider-navigate").is_empty());
    assert!(deps(&c, "a2-fetcher-move").is_empty());
    assert_eq!(deps(&c, "a3-fetcher-grasp"), ["a2-fetcher-move"]);
    assert_eq!(deps(&c, "a4-fetcher-carry"), ["a3-fetcher-grasp"]);
}

#[test]
fn guider_arrival_never_gates_fetcher_manipulation() {
    let c = compiled(Schedule::Parallel);
    for a in c.actions.iter().filter(|a| a.robot == "fetcher") {
        assert!(!a.deps.iter().any(|d| d.contains("guider")), "{} depends on the guider: {:?}", a.id, a.deps);
    }
}

#[test]
fn sequential_is_one_chain() {
    let c = compiled(Schedule::Sequential);
    assert_eq!(c.levels.iter().map(Vec::len).collect::<Vec<_>>(), [1, 1, 1, 1]);
    assert!(c.actions[0].deps.is_empty());
    for w in c.actions.windows(2) {
        assert_eq!(w[1].deps, [w[0].id.clone()]);
    }
}

#[test]
fn ids_are_stable_across_list_order() {
    let reg = Registry::get("home").unwrap();
    let mut p = scripted_plan(reg, Schedule::Parallel);
    p.actions.swap(0, 1); // same step, other list order
    let c = compile(&p, Schedule::Parallel).unwrap();
    assert_eq!(c.actions[0].id, "a1-fetcher-move");
    assert_eq!(compile(&p, Schedule::Parallel).unwrap(), c);
    p.actions.reverse();
    let c2 = compile(&p, Schedule::Parallel).unwrap();
    assert_eq!(c2.actions.last().unwrap().id, "a4-fetcher-carry");
}

#[test]
fn three_robots_get_three_branches() {
    let a = |step, robot: &str, skill: &str| Action { step, robot: robot.into(), skill: skill.into(), target: "t".into(), params: Default::default() };
    let p = Plan { actions: vec![a(1, "r1", "move"), a(1, "r2", "move"), a(2, "r3", "move"), a(3, "r1", "grasp")] };
    // Level sizes 2-1-1 match the parallel shape; dependencies stay per robot.
    let c = compile(&p, Schedule::Parallel).unwrap();
    assert!(c.actions[2].deps.is_empty(), "r3 waits on nobody");
    assert_eq!(c.actions[3].deps, ["a1-r1-move"]);
}

#[test]
fn wrong_level_shape_is_rejected() {
    let reg = Registry::get("home").unwrap();
    let e = compile(&scripted_plan(reg, Schedule::Sequential), Schedule::Parallel).unwrap_err();
    match e {
        Error::Validation(v) => assert_eq!(v[0].rule, "schedule.structure"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn compile_plan_json_round_trip() {
    let reg = Registry::get("supermarket").unwrap();
    let text = scripted_plan(reg, Schedule::Parallel).to_json();
    let out: serde_json::Value = serde_json::from_str(&compile_plan_json(&text, "parallel").unwrap()).unwrap();
    assert_eq!(out["actions"][3]["params"]["destination"], "rest_bench");
    assert_eq!(out["levels"][0][1], "a2-fetcher-move");
    assert!(compile_plan_json("{}", "parallel").is_err());
    assert!(matches!(compile_plan_json(&text, "diagonal"), Err(Error::Config(_))));
}
