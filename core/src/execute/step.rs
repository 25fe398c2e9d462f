//! The state machine: per-substep evaluation of the running actions' terminal predicates, the
//! grasp phase sequence (STAGE → APPROACH → CLOSE → LIFT → HOLD), releases, failure propagation
//! and the commands for the next control tick (timing rules in the module doc of `execute`).
use super::abi::{field, Mode, Skill, Target, NFIELD, NROBOT, NROUTE, ROBOTS, ROUTES};
use super::results::{HoldTrace, Transition, TRACE_EVERY_FRAMES};
use super::{ActionState, Commands, Event, Executor, Failure, B_DELIVERY, B_GRASP, B_LIFT, B_PICKUP, B_RETAIN, B_VISIT};
use crate::error::{Error, Result};
use crate::gates::{self, Gate, HoldWindow};

impl Executor {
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
            if self.w_active[w] && stepped(w) {
                self.check_time(w, snapshot[w * nsub * NFIELD + field::TIME_S])?;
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

    /// World `w`'s first substep time `t0` must be finite and after the last one it stepped.
    fn check_time(&self, w: usize, t0: f64) -> Result<()> {
        if !t0.is_finite() || (self.w_started[w] && t0 <= self.w_time_s[w]) {
            return Err(Error::Shape(format!(
                "snapshot time_s of world {w}, substep 0: expected finite and later than the previous substep ({}), found {t0}",
                self.w_time_s[w]
            )));
        }
        Ok(())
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
            let mut failed = [(0usize, 0usize, Failure::Gate(Gate::PlanInvalid)); NROBOT];
            let mut nfailed = 0;
            for (r, ev) in events.iter().enumerate() {
                match *ev {
                    Event::None => {}
                    Event::Succeeded => {
                        self.succeed(w, r, t);
                        any_success = true;
                    }
                    Event::Failed(f) => {
                        failed[nfailed] = (r, self.rb_action[w * NROBOT + r] as usize, f);
                        nfailed += 1;
                        self.fail_action(w, r, t, f);
                    }
                }
            }
            if nfailed > 0 {
                if self.can_suspend(w) {
                    // replanning: the failed branch waits for its repair, the other goes on
                    self.suspend(w, t, row, &failed[..nfailed]);
                } else {
                    self.end_world(w, t, false);
                    return;
                }
            }
            if self.w_remaining[w] == 0 {
                self.end_world(w, t, true);
                return;
            }
            if any_success {
                self.release(w, t, row);
            }
            if t >= self.cfg.episode_timeout_s {
                self.record_failure(w, Gate::EpisodeTimeout, None);
                self.end_world(w, t, false);
                return;
            }
        }
        self.keep_row(w, &rows[(nsub - 1) * NFIELD..]);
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
                    if self.w_z0_at_approach[w] {
                        self.w_z0[w] = row[field::OBJECT_Z];
                        self.w_z0_at_approach[w] = false;
                    }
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
                    Event::Failed(Failure::Gate(Gate::GraspBilateralContact))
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
                        Event::Failed(Failure::Gate(Gate::LiftPeakRise))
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
                Skill::Navigate => Gate::NavigateTimeout,
                Skill::Move => Gate::MoveTimeout,
                Skill::Carry => Gate::CarryTimeout,
                Skill::Grasp => Gate::GraspTimeout,
            }))
        } else {
            Event::None
        }
    }

    pub(super) fn set_mode(&mut self, w: usize, r: usize, mode: Mode, route: i32, t: f64) {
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
                self.fail_action(w, r, t, Failure::Gate(Gate::SnapshotNonFinite));
                failed = true;
            }
        }
        if !failed {
            self.record_failure(w, Gate::SnapshotNonFinite, None);
        }
        self.end_world(w, t, false);
    }

    fn record_failure(&mut self, w: usize, gate: Gate, action: Option<usize>) {
        if self.w_first_failed[w].is_none() {
            self.w_first_failed[w] = Some(gate);
            self.w_failed_action[w] = action;
        }
        self.w_failed_checks[w].push(gate);
    }

    /// Start every pending action whose dependencies all succeeded and whose robot is idle
    /// (lowest index first), then put robots left without an action in IDLE or DONE.
    pub(super) fn release(&mut self, w: usize, t: f64, row: &[f64]) {
        for a in self.w_act[w].clone() {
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
                    // rise is measured from the object height at grasp start; a repair's grasp
                    // measures it when its STAGE ends, once the re-opened jaw has let the object
                    // settle (it may still be held above its support at the failure)
                    self.w_z0[w] = row[field::OBJECT_Z];
                    self.w_z0_at_approach[w] = self.w_attempts[w] > 0;
                    self.w_peak_rise_m[w] = f64::NEG_INFINITY;
                    self.w_hold[w] = HoldWindow::default();
                    // measurements, trace and window gates are those of this attempt (a repair's
                    // grasp starts them again; the first grasp finds them at their initial values)
                    self.w_hold_evaluated[w] = false;
                    self.w_lift_frames_seen[w] = 0;
                    self.w_trace[w] = HoldTrace { every_frames: TRACE_EVERY_FRAMES, ..HoldTrace::default() };
                    self.w_trace_frames[w] = 0;
                    self.w_sync[w] = false;
                    for b in [B_GRASP, B_LIFT, B_RETAIN] {
                        self.w_terminal[w][b] = false;
                    }
                    self.set_mode(w, r, Mode::Stage, -1, t);
                }
            }
        }
        for r in 0..NROBOT {
            let rb = w * NROBOT + r;
            if !self.rb_has_actions[rb] || self.rb_action[rb] >= 0 {
                continue;
            }
            let pending = (self.w_act[w].clone())
                .any(|a| self.act_robot[a] as usize == r && self.act_state[a] == ActionState::Pending);
            let mode = if pending { Mode::Idle } else { Mode::Done };
            if self.rb_mode[rb] != mode {
                self.set_mode(w, r, mode, -1, t);
            }
        }
    }

    pub(super) fn end_world(&mut self, w: usize, t: f64, success: bool) {
        self.restore_feedback(w);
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

    /// Advance world `w` alone over its rows `(nsub, NFIELD)`, flat, and write its commands, as
    /// [`Executor::step_worlds`] with only `w` advanced (the kinematic run, `crate::kinematic`,
    /// calls it once per tick). An inactive world is left as it is.
    pub fn step_world_rows(&mut self, w: usize, rows: &[f64], nsub: usize) -> Result<()> {
        if w >= self.nworld || nsub == 0 || rows.len() != nsub * NFIELD {
            return Err(Error::Shape(format!(
                "step_world_rows: expected a world below {} and nsub >= 1 rows of {NFIELD} values, found world {w}, nsub {nsub}, {} values",
                self.nworld,
                rows.len()
            )));
        }
        if !self.w_active[w] {
            return Ok(());
        }
        self.check_time(w, rows[field::TIME_S])?;
        self.step_world(w, rows, nsub);
        self.write_commands_of(w);
        Ok(())
    }

    pub(super) fn write_commands(&mut self) {
        for w in 0..self.nworld {
            self.write_commands_of(w);
        }
    }

    pub(super) fn write_commands_of(&mut self, w: usize) {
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

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests: a failed unwrap is the failure report
mod tests {
    use super::super::test_support::{ends, spec, PAR};
    use super::super::{field, ActionState, Error, Executor, Mode, GATE_NON_FINITE, NFIELD};
    use crate::config::GateConfig;

    #[test]
    fn snapshot_shape_is_checked() {
        let mut ex = Executor::new(&[spec(PAR, "parallel")], GateConfig::default(), &ends(1), 0.005).expect("ok");
        let e = ex.step(&[0.0; 22], [1, 1, 22]).unwrap_err().to_string();
        assert!(e.contains("expected shape (1, nsub >= 1, 23)") && e.contains("found shape (1, 1, 22)"), "{e}");
        let e = ex.step(&[0.0; 23], [1, 2, 23]).unwrap_err().to_string();
        assert!(e.contains("found shape (1, 2, 23) with 23 values"), "{e}");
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
        // the hold window must fit in the episode (GateConfig::validate)
        let cfg = GateConfig { episode_timeout_s: 0.05, hold_s: 0.01, ..GateConfig::default() };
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

    #[test]
    fn non_finite_snapshot_fails_the_running_actions() {
        let mut ex = Executor::new(&[spec(PAR, "parallel")], GateConfig::default(), &ends(1), 0.005).expect("ok");
        let mut row = [0.0; NFIELD];
        row[field::OBJECT_QW] = 1.0;
        ex.step(&row, [1, 1, NFIELD]).expect("step");
        row[field::TIME_S] = 0.005;
        row[field::OBJECT_Z] = f64::NAN;
        ex.step(&row, [1, 1, NFIELD]).expect("step");
        assert!(ex.done());
        let r = &ex.results()[0];
        assert_eq!(r.first_failed_gate.as_deref(), Some(GATE_NON_FINITE));
        // both branches were running: both fail, the first (guider) names the failed action
        assert_eq!(r.failed_checks, vec![GATE_NON_FINITE; 2]);
        assert_eq!(r.failed_action.as_deref(), Some("a1"));
        assert_eq!(r.actions[0].state, ActionState::Failed);
        assert_eq!(r.actions[1].state, ActionState::Failed);
        assert_eq!(r.actions[1].end_s, Some(0.005));
    }
}