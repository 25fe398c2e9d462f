//! Result assembly: one [`WorldResult`] per world (the run record's shapes, field for field), and
//! the mode-transition and lift/hold trace types it carries.
use serde::Serialize;

use super::abi::NROBOT;
use super::{ActionState, Executor, B_DELIVERY, B_GRASP, B_LIFT, B_PICKUP, B_RETAIN, B_VISIT};

/// One mode change of one robot, timestamped with the substep's `time_s`.
#[derive(Debug, Clone, Serialize)]
pub struct Transition {
    pub robot: &'static str,
    pub mode: &'static str,
    /// Route name for NAVIGATE/MOVE/CARRY, null otherwise.
    pub route: Option<&'static str>,
    pub time_s: f64,
}

impl Executor {
    /// Per-world results (see `WorldResult`).
    pub fn results(&self) -> Vec<WorldResult> {
        (0..self.nworld).map(|w| self.world_result(w)).collect()
    }

    /// The results of the worlds `worlds` (indices), in that order; `None` if one is out of range.
    /// The runner asks for the worlds that have just ended, not the whole batch.
    pub fn results_of(&self, worlds: &[usize]) -> Option<Vec<WorldResult>> {
        worlds.iter().map(|&w| (w < self.nworld).then(|| self.world_result(w))).collect()
    }

    /// Per-world results as JSON strings.
    pub fn results_json(&self) -> Vec<String> {
        self.results()
            .iter()
            .map(|r| serde_json::to_string(r).unwrap_or_default())
            .collect()
    }

    /// World `w`'s actions with their states and times (the result's `actions`).
    pub(super) fn action_results(&self, w: usize) -> Vec<ActionResult> {
        self.w_act[w]
            .clone()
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
            .collect()
    }

    fn world_result(&self, w: usize) -> WorldResult {
        let actions = self.action_results(w);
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
            first_failed_gate: self.w_first_failed[w].map(|g| g.id().to_string()),
            failed_action: self.w_failed_action[w].map(|a| self.act_meta[a].id.clone()),
            failed_checks: self.w_failed_checks[w].iter().map(|g| g.id().to_string()).collect(),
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
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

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
