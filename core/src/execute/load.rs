//! The executor's plan loader: compiled plan JSON (`compile_plan` output, or a hand-written plan of
//! the same shape) becomes the flat action arrays of one world, or `execute.*` violations.
//!
//! This is a second reader of plans, after `validate.rs` / `compile.rs`, on purpose: the executor
//! takes JSON across the Python boundary and must not assume it came from the compiler. Several of
//! its rules restate validator rules for that input: `execute.skill` (`skill.unknown`),
//! `execute.target` (`target.kind`, `carry.destination`), `execute.robot` for grasp/carry by the
//! fetcher (`capability.skill`), `execute.objectives` and `execute.schedule`
//! (`schedule.structure`), and the local [`CompiledPlan`] mirrors `compile::CompiledPlan` (here
//! without `deny_unknown_fields`, `levels` optional, `step` any integer). Others are the
//! executor's own: `execute.plan_json`, `execute.plan_size`, `execute.action_id`, `execute.deps`
//! (dangling ids, cycles), `execute.robot_order`, `execute.station`, `execute.route`,
//! `execute.route_end`. Sharing the validator's code would need a registry and change which
//! inputs are accepted and the messages, so the rules stay separate.
use serde::Deserialize;

use super::abi::{route_for, Skill, Station, Target, NROBOT, NROUTE, ROBOTS, ROUTES, SKILLS};
use super::{ActionMeta, ActionState, Executor, Mode};
use crate::error::Violation;
use crate::gates::Gate;

/// The compiled plan JSON (`compile_plan` output), read with local types so the executor depends
/// only on the documented shape.
#[derive(Debug, Deserialize)]
pub(super) struct CompiledPlan {
    pub(super) actions: Vec<CompiledAction>,
    #[serde(default)]
    #[allow(dead_code)] // accepted as documented; execution follows `deps`, not the levels
    levels: Vec<Vec<String>>,
}

#[derive(Debug, Deserialize)]
pub(super) struct CompiledAction {
    pub(super) id: String,
    pub(super) step: i64,
    pub(super) robot: String,
    pub(super) skill: String,
    pub(super) target: String,
    #[serde(default)]
    pub(super) params: serde_json::Map<String, serde_json::Value>,
    #[serde(default)]
    pub(super) deps: Vec<String>,
}

/// A decoded plan: per action its robot index, skill, target, route id and dependency indices
/// (within the plan), and the index of the visit to the final station.
#[derive(Debug)]
pub(super) struct Decoded {
    pub(super) plan: CompiledPlan,
    pub(super) robot: Vec<usize>,
    pub(super) skill: Vec<Skill>,
    pub(super) target: Vec<Target>,
    pub(super) route: Vec<i32>,
    pub(super) deps: Vec<Vec<usize>>,
    pub(super) visit: Option<usize>,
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

impl Executor {
    pub(super) fn add_world(&mut self, w: usize, spec: &WorldSpec<'_>, violations: &mut Vec<Violation>) {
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
            self.w_first_failed[w] = Some(Gate::PlanInvalid);
            self.w_failed_checks[w] = vec![Gate::PlanInvalid];
            self.act_off.push(self.act_state.len());
            return;
        }
        let ids = self.w_ids[w].clone();
        let Some(dec) = self.decode(w, &ids, spec.schedule, spec.plan_json, violations) else {
            self.act_off.push(self.act_state.len());
            return;
        };
        let n = dec.plan.actions.len();
        self.append_actions(w, &dec, &vec![ActionState::Pending; n], &vec![f64::NAN; n], &vec![f64::NAN; n]);
        self.act_off.push(self.act_state.len());
        self.w_remaining[w] = n as u32;
        self.w_active[w] = true;
        for r in 0..NROBOT {
            let k = w * NROBOT + r;
            self.rb_mode[k] = if self.rb_has_actions[k] { Mode::Idle } else { Mode::Parked };
        }
    }

    /// Decode world `w`'s compiled plan JSON against its scene's ids (`[pickup, final, object]`) and
    /// schedule: every `execute.*` violation goes to `violations`, and `None` is returned if any.
    pub(super) fn decode(&self, w: usize, ids: &[String; 3], schedule: &str, plan_json: &str,
                         violations: &mut Vec<Violation>) -> Option<Decoded> {
        let here = |m: String| format!("world {w}: {m}");
        let before = violations.len();
        let mut dec_visit = None;
        let plan: CompiledPlan = match serde_json::from_str(plan_json) {
            Ok(p) => p,
            Err(e) => {
                violations.push(Violation::new(
                    "execute.plan_json",
                    here(format!("expected a compiled plan {{\"actions\": [...], \"levels\": [...]}}, found invalid JSON: {e}")),
                ));
                return None;
            }
        };
        let n = plan.actions.len();
        if n == 0 || n > 64 {
            violations.push(Violation::new(
                "execute.plan_size",
                here(format!("expected 1..=64 actions, found {n}")),
            ));
            return None;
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
            robot[i] = match ROBOTS.iter().position(|&r| r == a.robot) {
                Some(r) => r,
                None => {
                    violations.push(Violation::new(
                        "execute.robot",
                        at(format!("expected robot \"guider\" or \"fetcher\", found {:?}", a.robot)),
                    ));
                    0
                }
            };
            skill[i] = match Skill::from_id(&a.skill) {
                Some(s) => s,
                None => {
                    violations.push(Violation::new(
                        "execute.skill",
                        at(format!("expected skill {}, found {:?}", SKILLS.join("|"), a.skill)),
                    ));
                    Skill::Move
                }
            };
            let t = a.target.as_str();
            let want_object = matches!(skill[i], Skill::Grasp | Skill::Carry);
            target[i] = if want_object {
                if t != ids[2].as_str() {
                    violations.push(Violation::new(
                        "execute.target",
                        at(format!("expected object {:?}, found {t:?}", ids[2].as_str())),
                    ));
                }
                Target::Object
            } else if t == ids[0].as_str() {
                Target::Pickup
            } else if t == ids[1].as_str() {
                Target::Final
            } else {
                violations.push(Violation::new(
                    "execute.target",
                    at(format!(
                        "expected pickup station {:?} or final station {:?}, found {t:?}",
                        ids[0].as_str(), ids[1].as_str()
                    )),
                ));
                Target::Final
            };
            if skill[i] == Skill::Carry {
                if let Some(d) = a.params.get("destination") {
                    if d.as_str() != Some(ids[1].as_str()) {
                        violations.push(Violation::new(
                            "execute.target",
                            at(format!("expected carry destination {:?}, found {d}", ids[1].as_str())),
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
            if (schedule == "sequential") != (guider_acts == 0) {
                violations.push(Violation::new(
                    "execute.schedule",
                    here(format!("expected guider actions only in a parallel plan, found {guider_acts} under {:?}", schedule)),
                ));
            }
            dec_visit = visit;
        }
        if violations.len() != before {
            return None;
        }
        Some(Decoded { plan, robot, skill, target, route, deps, visit: dec_visit })
    }

    /// Append a decoded plan's actions to the flat arrays with the given states and times (the
    /// world's range is set by the caller); marks the robots that have actions.
    pub(super) fn append_actions(&mut self, w: usize, dec: &Decoded, state: &[ActionState], start_s: &[f64], end_s: &[f64]) {
        let Decoded { plan, robot, skill, target, route, deps, visit } = dec;
        let base = self.act_state.len();
        if let Some(v) = visit {
            self.w_visit_action[w] = base + v;
        }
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
            self.act_state.push(state[i]);
            self.act_start_s.push(start_s[i]);
            self.act_end_s.push(end_s[i]);
            self.act_meta.push(ActionMeta {
                id: a.id.clone(),
                step: a.step,
                robot: ROBOTS[robot[i]],
                skill: a.skill.clone(),
                target: a.target.clone(),
            });
            self.rb_has_actions[w * NROBOT + robot[i]] = true;
        }
    }
}


#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests: a failed unwrap is the failure report
mod tests {
    use super::super::test_support::{ends, spec, PAR};
    use super::super::{Error, Executor, Mode};
    use crate::config::GateConfig;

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
}
