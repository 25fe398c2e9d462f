//! Replanning (`--replan K`): a failed gate suspends its branch and emits a [`Feedback`] event
//! instead of ending the episode, while the world has repairs left; [`Executor::apply_repair`]
//! then loads the repaired plan (or gives up) and the executor resumes.
//!
//! Rules (docs/ARCHITECTURE.md, "Executor contract", "Repairs"):
//! - Only action gates suspend (the gates of a running action's predicates: timeouts, grasp,
//!   lift, hold). `episode.timeout` and `snapshot.non_finite` end the world as before.
//! - With `replan_max` 0 (the default) nothing here runs: a failure ends the world at once.
//! - At a suspension the failed action is `failed`, its robot goes IDLE, and the failure moves
//!   from the world's result fields into the feedback; the other branch goes on. A later failure
//!   while the world waits joins the same feedback.
//! - `apply_repair(w, Some(plan))` loads the effective plan (the kept actions by their ids, the
//!   repair's new ones) as the world's actions and releases what is ready at the world's current
//!   time; the failed actions stay in the world's action list, `failed`, before the plan's. The
//!   result's `first_failed_gate` and `failed_checks` then describe failures after the repair.
//! - `apply_repair(w, None)` gives up: the feedback's failure becomes the world's again and the
//!   world ends at its current time. A world that ends while waiting (episode timeout) keeps the
//!   feedback's failure first.
use serde::Serialize;

use super::abi::{field, Mode, Skill, NFIELD, NROBOT, ROBOTS};
use super::results::ActionResult;
use super::{ActionMeta, ActionState, Executor, Failure};
use crate::error::{Error, Result, Violation};
use crate::gates::Gate;

/// One gate of a failed action: its id, what was measured (null where there is no number, e.g. a
/// timeout reached) and the threshold it was held to (units in the gate config's names).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GateReading {
    pub gate: &'static str,
    pub measurement: Option<f64>,
    pub threshold: f64,
    /// The gate config field the threshold comes from.
    pub threshold_field: &'static str,
}

/// One failed action of a feedback event.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FailedAction {
    pub action: String,
    pub robot: &'static str,
    pub skill: String,
    pub target: String,
    pub time_s: f64,
    pub gates: Vec<GateReading>,
}

/// The feedback event of a suspended world (what a repair request reports).
#[derive(Debug, Clone, Serialize)]
pub struct Feedback {
    pub world: usize,
    /// Mission time of the first failure.
    pub time_s: f64,
    /// The repair this feedback asks for: 1 for the episode's first, up to `replan_max`.
    pub attempt: u32,
    pub failed: Vec<FailedAction>,
    /// Every action of the world's current plan with its state (done, running, pending, failed).
    pub actions: Vec<ActionResult>,
    /// Root positions (x, y) of the guider and the fetcher at the failure.
    pub robots_xy: [[f64; 2]; NROBOT],
    /// The object's true pose at the failure: position (m) and quaternion (w, x, y, z).
    pub object_pose: [f64; 7],
}

impl Executor {
    /// Allow `k[w]` repairs in world `w`'s episode (0, the default: a failed gate ends it).
    pub fn set_replan(&mut self, k: &[u32]) -> Result<()> {
        if k.len() != self.nworld {
            return Err(Error::Shape(format!("replan: expected {} counts (one per world), found {}", self.nworld, k.len())));
        }
        self.replan_max = k.to_vec();
        Ok(())
    }

    pub fn replan(&self) -> &[u32] {
        &self.replan_max
    }

    /// True while world `w` waits for a repair.
    pub fn awaiting(&self, w: usize) -> bool {
        self.w_feedback.get(w).is_some_and(Option::is_some)
    }

    /// The feedback of every world waiting for a repair, by world.
    pub fn feedback(&self) -> Vec<&Feedback> {
        self.w_feedback.iter().flatten().collect()
    }

    /// Whether a failure of world `w` now suspends it instead of ending it.
    pub(super) fn can_suspend(&self, w: usize) -> bool {
        self.w_feedback[w].is_some() || self.w_attempts[w] < self.replan_max[w]
    }

    /// Suspend the failed branches of world `w` at substep time `t` (module doc). `events`: this
    /// substep's events per robot, whose failed actions `fail_action` has already recorded.
    pub(super) fn suspend(&mut self, w: usize, t: f64, row: &[f64], failed: &[(usize, usize, Failure)]) {
        let mut items = Vec::new();
        for &(r, a, f) in failed {
            let gates = match f {
                Failure::Gate(g) => vec![self.reading(w, a, g, t)],
                Failure::Hold(v) => v.failed().map(|g| self.reading(w, a, g, t)).collect(),
            };
            let m = &self.act_meta[a];
            items.push(FailedAction { action: m.id.clone(), robot: ROBOTS[r], skill: m.skill.clone(), target: m.target.clone(), time_s: t, gates });
            self.set_mode(w, r, Mode::Idle, -1, t);
        }
        // the failure now lives in the feedback; the result fields describe what follows a repair
        self.w_first_failed[w] = None;
        self.w_failed_action[w] = None;
        self.w_failed_checks[w].clear();
        let q = field::OBJECT_X;
        let object_pose = [row[q], row[q + 1], row[q + 2], row[field::OBJECT_QW], row[field::OBJECT_QW + 1], row[field::OBJECT_QW + 2], row[field::OBJECT_QW + 3]];
        let robots_xy = [0, 1].map(|r| [row[field::ROOT_X[r]], row[field::ROOT_X[r] + 1]]);
        let actions = self.action_results(w);
        match &mut self.w_feedback[w] {
            Some(fb) => {
                fb.failed.extend(items);
                fb.actions = actions;
            }
            slot @ None => {
                self.w_attempts[w] += 1;
                *slot = Some(Feedback { world: w, time_s: t, attempt: self.w_attempts[w], failed: items, actions, robots_xy, object_pose });
            }
        }
    }

    fn reading(&self, w: usize, a: usize, g: Gate, t: f64) -> GateReading {
        let c = &self.cfg;
        let h = &self.w_hold[w];
        let fin = |x: f64| x.is_finite().then_some(x);
        let (measurement, threshold, threshold_field) = match g {
            Gate::NavigateTimeout => (Some(t - self.act_start_s[a]), c.navigate_timeout_s, "navigate_timeout_s"),
            Gate::MoveTimeout => (Some(t - self.act_start_s[a]), c.move_timeout_s, "move_timeout_s"),
            Gate::CarryTimeout => (Some(t - self.act_start_s[a]), c.carry_timeout_s, "carry_timeout_s"),
            Gate::GraspTimeout => (Some(t - self.act_start_s[a]), f64::MAX, "grasp"),
            Gate::GraspBilateralContact => (Some(0.0), 1.0, "bilateral contact in close_timeout_s"),
            Gate::LiftPeakRise => (fin(self.w_peak_rise_m[w]), c.lift_min_m, "lift_min_m"),
            Gate::HoldRetainedRise => (fin(h.retained_rise_m), c.retained_rise_min_m, "retained_rise_min_m"),
            Gate::HoldContactFraction => (Some(h.contact_fraction()), c.hold_contact_fraction_min, "hold_contact_fraction_min"),
            Gate::HoldFinalContact => (Some(if h.final_contact { 1.0 } else { 0.0 }), 1.0, "final bilateral contact"),
            Gate::HoldSeparation => (fin(h.min_separation_m), c.separation_min_m, "separation_min_m"),
            Gate::HoldTilt => (fin(h.max_tilt_deg), c.tilt_max_deg, "tilt_max_deg"),
            Gate::HoldGraspReference => (fin(h.max_grasp_ref_distance_m), c.grasp_ref_distance_max_m, "grasp_ref_distance_max_m"),
            // episode-level gates never suspend; a gate added without a reading here reports none
            _ => (None, f64::NAN, "none"),
        };
        GateReading { gate: g.id(), measurement, threshold, threshold_field }
    }

    /// A world that ends while it waits keeps the feedback's failure first (module doc).
    pub(super) fn restore_feedback(&mut self, w: usize) {
        let Some(fb) = self.w_feedback[w].take() else { return };
        let gates: Vec<Gate> = fb.failed.iter().flat_map(|f| f.gates.iter().filter_map(|g| Gate::from_id(g.gate))).collect();
        let first_action = fb.failed.first().and_then(|f| self.w_act[w].clone().find(|&a| self.act_meta[a].id == f.action));
        let later = std::mem::take(&mut self.w_failed_checks[w]);
        self.w_first_failed[w] = gates.first().copied().or(self.w_first_failed[w]);
        self.w_failed_action[w] = first_action.or(self.w_failed_action[w]);
        self.w_failed_checks[w] = gates.into_iter().chain(later).collect();
    }

    /// Resume world `w` with a repaired plan (its compiled effective plan JSON), or give up
    /// (`None`); module doc. A plan the loader rejects is `Error::Validation` (rules `execute.*`)
    /// and leaves the world waiting.
    pub fn apply_repair(&mut self, w: usize, plan_json: Option<&str>) -> Result<()> {
        if !self.awaiting(w) {
            return Err(Error::Config(format!("apply_repair: expected a world waiting for a repair, found world {w} not waiting")));
        }
        let t = self.w_time_s[w];
        let Some(plan_json) = plan_json else {
            self.end_world(w, t, false);
            self.write_commands_of(w);
            return Ok(());
        };
        let mut violations = Vec::new();
        let ids = self.w_ids[w].clone();
        let schedule = self.schedules[w].clone();
        let Some(dec) = self.decode(w, &ids, &schedule, plan_json, &mut violations) else {
            return Err(Error::Validation(violations));
        };
        let old = self.w_act[w].clone();
        let here = |m: String| format!("world {w}: {m}");
        // decoded action i -> the old action it keeps
        let mut kept: Vec<Option<usize>> = vec![None; dec.plan.actions.len()];
        for (i, a) in dec.plan.actions.iter().enumerate() {
            if let Some(j) = old.clone().find(|&j| self.act_meta[j].id == a.id) {
                let m = &self.act_meta[j];
                if self.act_state[j] == ActionState::Failed {
                    violations.push(Violation::new("execute.repair_id", here(format!("action {:?}: expected a new id for a repeated action, found the id of a failed one", a.id))));
                } else if m.robot != ROBOTS[dec.robot[i]] || m.skill != a.skill || m.target != a.target {
                    violations.push(Violation::new("execute.repair_id", here(format!("action {:?}: expected {} {} {} as before, found {} {} {}", a.id, m.robot, m.skill, m.target, a.robot, a.skill, a.target))));
                }
                kept[i] = Some(j);
            }
        }
        for j in old.clone() {
            if matches!(self.act_state[j], ActionState::Succeeded | ActionState::Running) && !kept.contains(&Some(j)) {
                violations.push(Violation::new("execute.repair_drops", here(format!("expected the repaired plan to keep {} action {:?}, found it missing", state_name(self.act_state[j]), self.act_meta[j].id))));
            }
        }
        if !violations.is_empty() {
            return Err(Error::Validation(violations));
        }
        // new range: the failed actions (history) and the kept ones in their old order, then the new ones
        enum Src {
            Old(usize),
            Dec(usize),
        }
        let mut order = Vec::new();
        for j in old.clone() {
            match self.act_state[j] {
                ActionState::Failed => order.push(Src::Old(j)),
                ActionState::Succeeded | ActionState::Running => {
                    order.push(Src::Dec(kept.iter().position(|&k| k == Some(j)).unwrap_or(usize::MAX)))
                }
                ActionState::Pending => {}
            }
        }
        for (i, k) in kept.iter().enumerate() {
            if k.map_or(true, |j| self.act_state[j] == ActionState::Pending) {
                order.push(Src::Dec(i));
            }
        }
        let base = self.act_state.len();
        let mut pos_of_dec = vec![usize::MAX; dec.plan.actions.len()];
        for (p, s) in order.iter().enumerate() {
            if let Src::Dec(i) = s {
                pos_of_dec[*i] = base + p;
            }
        }
        let mut remaining = 0u32;
        for s in &order {
            match *s {
                Src::Old(j) => {
                    self.push_action(self.act_robot[j], self.act_skill[j], self.act_target[j], self.act_route[j], self.act_timeout_s[j], &[],
                                     self.act_state[j], self.act_start_s[j], self.act_end_s[j], self.act_meta[j].clone());
                }
                Src::Dec(i) => {
                    let a = &dec.plan.actions[i];
                    let (state, start, end) = kept[i].map_or((ActionState::Pending, f64::NAN, f64::NAN), |j| (self.act_state[j], self.act_start_s[j], self.act_end_s[j]));
                    if state != ActionState::Succeeded {
                        remaining += 1;
                    }
                    let deps: Vec<usize> = dec.deps[i].iter().map(|&d| pos_of_dec[d]).collect();
                    let meta = ActionMeta { id: a.id.clone(), step: a.step, robot: ROBOTS[dec.robot[i]], skill: a.skill.clone(), target: a.target.clone() };
                    let new_index = self.act_state.len();
                    self.push_action(dec.robot[i] as u8, dec.skill[i], dec.target[i], dec.route[i], self.timeout_of(dec.skill[i]), &deps, state, start, end, meta);
                    if state == ActionState::Running {
                        self.rb_action[w * NROBOT + dec.robot[i]] = new_index as i32;
                    }
                }
            }
        }
        self.w_act[w] = base..self.act_state.len();
        if let Some(v) = dec.visit {
            self.w_visit_action[w] = pos_of_dec[v];
        }
        self.w_remaining[w] = remaining;
        self.w_feedback[w] = None;
        let row = self.w_last_row[w];
        self.release(w, t, &row);
        self.write_commands_of(w);
        Ok(())
    }

    pub(super) fn timeout_of(&self, skill: Skill) -> f64 {
        match skill {
            Skill::Navigate => self.cfg.navigate_timeout_s,
            Skill::Move => self.cfg.move_timeout_s,
            Skill::Carry => self.cfg.carry_timeout_s,
            // grasp is bounded by its own phase windows
            Skill::Grasp => f64::INFINITY,
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn push_action(&mut self, robot: u8, skill: Skill, target: super::abi::Target, route: i32, timeout_s: f64, deps: &[usize],
                   state: ActionState, start_s: f64, end_s: f64, meta: ActionMeta) {
        self.act_robot.push(robot);
        self.act_skill.push(skill);
        self.act_target.push(target);
        self.act_route.push(route);
        self.act_timeout_s.push(timeout_s);
        self.act_deps.extend_from_slice(deps);
        self.act_dep_off.push(self.act_deps.len());
        self.act_state.push(state);
        self.act_start_s.push(start_s);
        self.act_end_s.push(end_s);
        self.act_meta.push(meta);
    }

    /// The world's last row, kept for a repair's release (only while replanning is on).
    #[inline]
    pub(super) fn keep_row(&mut self, w: usize, row: &[f64]) {
        if self.replan_max[w] > 0 && row.len() == NFIELD {
            self.w_last_row[w].copy_from_slice(row);
        }
    }
}

fn state_name(s: ActionState) -> &'static str {
    match s {
        ActionState::Pending => "pending",
        ActionState::Running => "running",
        ActionState::Succeeded => "succeeded",
        ActionState::Failed => "failed",
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests: a failed unwrap is the failure report
mod tests {
    use super::super::test_support::{ends, spec, PAR};
    use super::super::{field, ActionState, Error, Executor, Mode, NFIELD};
    use crate::config::GateConfig;

    /// Both robots at their route ends (route 0 for the guider, 3 for the fetcher), no contact.
    fn row(t: f64) -> [f64; NFIELD] {
        let mut r = [0.0; NFIELD];
        r[field::TIME_S] = t;
        r[field::ROOT_X[0]] = 5.0;
        r[field::ROOT_X[1]] = 2.0;
        r[field::ROOT_X[1] + 1] = 3.0;
        r[field::ROUTE_PROGRESS[0]] = 1.0;
        r[field::ROUTE_PROGRESS[1]] = 1.0;
        r[field::OBJECT_QW] = 1.0;
        r
    }

    /// Step one substep at a time until world 0 waits for a repair or ends; returns the time.
    fn run_until_feedback(ex: &mut Executor, mut k: usize) -> usize {
        while !ex.awaiting(0) && !ex.done() {
            ex.step(&row(k as f64 * 0.005), [1, 1, NFIELD]).unwrap();
            k += 1;
            assert!(k < 100_000);
        }
        k
    }

    const REPAIRED: &str = r#"{"actions":[
      {"id":"a1","step":1,"robot":"guider","skill":"navigate","target":"F","params":{},"deps":[]},
      {"id":"a2","step":1,"robot":"fetcher","skill":"move","target":"P","params":{},"deps":[]},
      {"id":"a3-r1","step":2,"robot":"fetcher","skill":"grasp","target":"O","params":{},"deps":["a2"]},
      {"id":"a4-r1","step":3,"robot":"fetcher","skill":"carry","target":"O","params":{"destination":"F"},"deps":["a3-r1"]}]}"#;

    #[test]
    fn a_failed_grasp_suspends_and_a_repair_resumes_it() {
        let mut ex = Executor::new(&[spec(PAR, "parallel")], GateConfig::default(), &ends(1), 0.005).unwrap();
        ex.set_replan(&[1]).unwrap();
        let k = run_until_feedback(&mut ex, 0);
        assert!(ex.awaiting(0) && !ex.done());
        let fb = ex.feedback()[0].clone();
        assert_eq!(fb.attempt, 1);
        assert_eq!(fb.failed[0].action, "a3");
        assert_eq!(fb.failed[0].gates[0].gate, "grasp.bilateral_contact");
        // the failure lives in the feedback, not in the result, while the world waits
        let r = &ex.results()[0];
        assert!(r.first_failed_gate.is_none() && r.active);
        assert_eq!(ex.commands().mode[1], Mode::Idle as i32);
        // a plan that drops a succeeded action or reuses the failed id is refused, the world still waits
        let reuse = REPAIRED.replace("a3-r1", "a3");
        let e = ex.apply_repair(0, Some(&reuse)).unwrap_err();
        assert!(matches!(&e, Error::Validation(v) if v.iter().any(|x| x.rule == "execute.repair_id")), "{e}");
        assert!(ex.awaiting(0));
        ex.apply_repair(0, Some(REPAIRED)).unwrap();
        assert!(!ex.awaiting(0));
        assert_eq!(ex.commands().mode[1], Mode::Stage as i32);
        let r = &ex.results()[0];
        let states: Vec<_> = r.actions.iter().map(|a| (a.id.as_str(), a.state)).collect();
        assert!(states.contains(&("a3", ActionState::Failed)) && states.contains(&("a3-r1", ActionState::Running)), "{states:?}");
        // the second grasp fails too: no repairs left, the episode ends with that gate
        run_until_feedback(&mut ex, k);
        assert!(ex.done());
        let r = &ex.results()[0];
        assert_eq!(r.first_failed_gate.as_deref(), Some("grasp.bilateral_contact"));
        assert_eq!(r.failed_action.as_deref(), Some("a3-r1"));
        assert!(!r.success);
    }

    #[test]
    fn giving_up_ends_the_world_with_the_feedbacks_failure() {
        let mut ex = Executor::new(&[spec(PAR, "parallel")], GateConfig::default(), &ends(1), 0.005).unwrap();
        ex.set_replan(&[2]).unwrap();
        run_until_feedback(&mut ex, 0);
        ex.apply_repair(0, None).unwrap();
        assert!(ex.done() && !ex.awaiting(0));
        let r = &ex.results()[0];
        assert_eq!(r.first_failed_gate.as_deref(), Some("grasp.bilateral_contact"));
        assert_eq!(r.failed_action.as_deref(), Some("a3"));
        assert!(ex.apply_repair(0, None).is_err(), "a world that does not wait takes no repair");
    }

    #[test]
    fn without_replanning_a_failure_ends_the_world() {
        let mut ex = Executor::new(&[spec(PAR, "parallel")], GateConfig::default(), &ends(1), 0.005).unwrap();
        run_until_feedback(&mut ex, 0);
        assert!(ex.done() && ex.feedback().is_empty());
        assert!(ex.set_replan(&[1, 1]).is_err());
    }
}
