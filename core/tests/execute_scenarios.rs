//! Executor state machines driven end to end by a small kinematic fake simulator (synthetic
//! struct-of-arrays snapshots): full parallel and sequential success, each failure path of
//! paper §4.2 (gripper never closes, heavy object, lost guider, pickup timeout), every gate
//! threshold on both sides through the full pipeline, DAG order of recorded actions, determinism.
//!
//! The fake simulator only reads the executor's commands and writes snapshots, like the real one:
//! outcomes come from the synthetic physics, never from the test.
use guidefetch_core::config::GateConfig;
use guidefetch_core::execute::{field, ActionState, Commands, Executor, Mode, WorldResult, WorldSpec, NFIELD, NROUTE};
use guidefetch_core::gates::Gate;

const DT: f64 = 0.005;
const NSUB: usize = 4;
const Z0: f64 = 0.80;

const PAR: &str = r#"{"actions":[
  {"id":"par-1-guider-navigate","step":1,"robot":"guider","skill":"navigate","target":"sofa_seat","params":{},"deps":[]},
  {"id":"par-1-fetcher-move","step":1,"robot":"fetcher","skill":"move","target":"kitchen_counter","params":{},"deps":[]},
  {"id":"par-2-fetcher-grasp","step":2,"robot":"fetcher","skill":"grasp","target":"handled_cup","params":{},"deps":["par-1-fetcher-move"]},
  {"id":"par-3-fetcher-carry","step":3,"robot":"fetcher","skill":"carry","target":"handled_cup","params":{"destination":"sofa_seat"},"deps":["par-2-fetcher-grasp"]}],
  "levels":[["par-1-guider-navigate","par-1-fetcher-move"],["par-2-fetcher-grasp"],["par-3-fetcher-carry"]]}"#;

const SEQ: &str = r#"{"actions":[
  {"id":"seq-1","step":1,"robot":"fetcher","skill":"move","target":"sofa_seat","params":{},"deps":[]},
  {"id":"seq-2","step":2,"robot":"fetcher","skill":"move","target":"kitchen_counter","params":{},"deps":["seq-1"]},
  {"id":"seq-3","step":3,"robot":"fetcher","skill":"grasp","target":"handled_cup","params":{},"deps":["seq-2"]},
  {"id":"seq-4","step":4,"robot":"fetcher","skill":"carry","target":"handled_cup","params":{"destination":"sofa_seat"},"deps":["seq-3"]}],
  "levels":[["seq-1"],["seq-2"],["seq-3"],["seq-4"]]}"#;

/// Route ends: guider final (8, 0); fetcher final (8, 1); pickup (4, 4).
const ROUTE_END: [[f64; 2]; NROUTE] = [[8.0, 0.0], [8.0, 1.0], [4.0, 4.0], [4.0, 4.0], [8.0, 1.0]];
const START: [[f64; 2]; 2] = [[0.0, 0.0], [0.0, 1.0]];

/// Synthetic physics knobs of one world.
#[derive(Debug, Clone, Copy)]
struct Physics {
    speed_mps: f64,
    /// The guider's transport ends this far beside (+y) the final waypoint (> 0.20 m: never arrives).
    guider_overshoot_m: f64,
    /// Route progress reported on the pickup routes saturates here (< 1: route never complete).
    pickup_progress_cap: f64,
    gripper_closes: bool,
    contact_delay_s: f64,
    lift_peak_m: f64,
    hold_retained_m: f64,
    /// The first N hold frames have no bilateral contact.
    hold_contact_drop_frames: u32,
    hold_final_contact: bool,
    hold_tilt_deg: f64,
    hold_separation_m: f64,
    grasp_ref_offset_m: f64,
}

impl Default for Physics {
    fn default() -> Self {
        Self {
            speed_mps: 1.0,
            guider_overshoot_m: 0.0,
            pickup_progress_cap: 1.0,
            gripper_closes: true,
            contact_delay_s: 0.2,
            lift_peak_m: 0.070,
            hold_retained_m: 0.062,
            hold_contact_drop_frames: 0,
            hold_final_contact: true,
            hold_tilt_deg: 4.0,
            hold_separation_m: 0.040,
            grasp_ref_offset_m: 0.12,
        }
    }
}

struct FakeWorld {
    p: Physics,
    t: f64,
    xy: [[f64; 2]; 2],
    route: [i32; 2],
    route_start: [[f64; 2]; 2],
    goal: [[f64; 2]; 2],
    progress: [f64; 2],
    mode: [i32; 2],
    frames_in_mode: [u32; 2],
    obj: [f64; 3],
    quat: [f64; 4],
    contact: bool,
    separation: f64,
}

impl FakeWorld {
    fn new(p: Physics) -> Self {
        Self {
            p,
            t: 0.0,
            xy: START,
            route: [-1; 2],
            route_start: START,
            goal: START,
            progress: [0.0; 2],
            mode: [-1; 2],
            frames_in_mode: [0; 2],
            obj: [4.0, 4.3, Z0],
            quat: [1.0, 0.0, 0.0, 0.0],
            contact: false,
            separation: 0.0,
        }
    }

    fn advance(&mut self, mode: [i32; 2], route: [i32; 2], sync: bool) {
        self.t += DT;
        for r in 0..2 {
            if mode[r] != self.mode[r] {
                self.mode[r] = mode[r];
                self.frames_in_mode[r] = 0;
            }
            self.frames_in_mode[r] += 1;
            if route[r] >= 0 && route[r] != self.route[r] {
                // new route: transport from the current root to its end (plus the overshoot knob)
                let end = ROUTE_END[route[r] as usize];
                let over = if route[r] == 0 { self.p.guider_overshoot_m } else { 0.0 };
                self.route_start[r] = self.xy[r];
                self.goal[r] = [end[0], end[1] + over];
                self.progress[r] = 0.0;
            }
            self.route[r] = route[r];
            if route[r] >= 0 {
                let (s, g) = (self.route_start[r], self.goal[r]);
                let len = (g[0] - s[0]).hypot(g[1] - s[1]).max(1e-12);
                let travelled = ((self.xy[r][0] - s[0]).hypot(self.xy[r][1] - s[1]) + self.p.speed_mps * DT).min(len);
                let f = travelled / len;
                self.xy[r] = [s[0] + f * (g[0] - s[0]), s[1] + f * (g[1] - s[1])];
                let cap = if matches!(route[r], 2 | 3) { self.p.pickup_progress_cap } else { 1.0 };
                self.progress[r] = f.min(cap);
            }
        }
        // fetcher manipulation physics
        let i = self.frames_in_mode[1] - 1; // frame index inside the current mode
        self.quat = [1.0, 0.0, 0.0, 0.0];
        match mode[1] {
            m if m == Mode::Close as i32 => {
                self.contact = self.p.gripper_closes && f64::from(i + 1) * DT >= self.p.contact_delay_s;
            }
            m if m == Mode::Lift as i32 => {
                // rise linearly to the peak over the first half of the (1.5 s) lift, then stay
                let f = (f64::from(i + 1) / 150.0).min(1.0);
                self.obj[2] = Z0 + f * self.p.lift_peak_m;
                self.separation = self.obj[2] - Z0;
            }
            m if m == Mode::Hold as i32 => {
                self.obj[2] = Z0 + self.p.hold_retained_m;
                let last = i == 199;
                self.contact = i >= self.p.hold_contact_drop_frames && (!last || self.p.hold_final_contact);
                let h = self.p.hold_tilt_deg.to_radians() / 2.0;
                self.quat = [h.cos(), h.sin(), 0.0, 0.0];
                self.separation = self.p.hold_separation_m;
            }
            _ => {}
        }
        if sync {
            self.obj[0] = self.xy[1][0];
            self.obj[1] = self.xy[1][1] + 0.3;
            self.contact = true;
        }
    }

    fn write_row(&self, row: &mut [f64]) {
        row[field::TIME_S] = self.t;
        for r in 0..2 {
            row[field::ROOT_X[r]] = self.xy[r][0];
            row[field::ROOT_X[r] + 1] = self.xy[r][1];
            row[field::ROUTE_PROGRESS[r]] = self.progress[r];
        }
        let c = if self.contact { 1.0 } else { 0.0 };
        row[field::STATOR_CONTACT] = c;
        row[field::JAW_CONTACT] = c;
        row[field::OBJECT_X..field::OBJECT_X + 3].copy_from_slice(&self.obj);
        row[field::OBJECT_QW..field::OBJECT_QW + 4].copy_from_slice(&self.quat);
        row[field::SEPARATION_M] = self.separation;
        let ee = [self.obj[0], self.obj[1], self.obj[2] + 0.05];
        row[field::EE_X..field::EE_X + 3].copy_from_slice(&ee);
        row[field::GRASP_REF_X..field::GRASP_REF_X + 3].copy_from_slice(&[ee[0] + self.p.grasp_ref_offset_m, ee[1], ee[2]]);
    }
}

struct Case {
    name: &'static str,
    schedule: &'static str,
    p: Physics,
}

fn case(name: &'static str, schedule: &'static str, f: impl FnOnce(&mut Physics)) -> Case {
    let mut p = Physics::default();
    f(&mut p);
    Case { name, schedule, p }
}

fn test_config() -> GateConfig {
    // paper thresholds; shorter (still generous) timeouts keep the failing cases fast
    GateConfig { navigate_timeout_s: 40.0, move_timeout_s: 40.0, carry_timeout_s: 40.0, episode_timeout_s: 120.0, ..GateConfig::default() }
}

/// Run a batch to completion; returns results and the number of ticks.
fn run(cases: &[Case]) -> (Vec<WorldResult>, Vec<String>, usize) {
    let specs: Vec<WorldSpec> = cases
        .iter()
        .map(|c| WorldSpec {
            plan_json: if c.schedule == "parallel" { PAR } else { SEQ },
            schedule: c.schedule,
            pickup_id: "kitchen_counter",
            final_id: "sofa_seat",
            object_id: "handled_cup",
        })
        .collect();
    let n = cases.len();
    let ends: Vec<f64> = (0..n).flat_map(|_| ROUTE_END.iter().flat_map(|e| e.iter().copied())).collect();
    let mut ex = Executor::new(&specs, test_config(), &ends, DT).expect("executor");
    let mut sims: Vec<FakeWorld> = cases.iter().map(|c| FakeWorld::new(c.p)).collect();
    // post-stabilization state: nsub = 1 at t = 0
    let mut snap = vec![0.0; n * NFIELD];
    for (w, s) in sims.iter().enumerate() {
        s.write_row(&mut snap[w * NFIELD..(w + 1) * NFIELD]);
    }
    ex.step(&snap, [n, 1, NFIELD]).expect("first step");
    let mut snap = vec![0.0; n * NSUB * NFIELD];
    let mut ticks = 0;
    while !ex.done() {
        ticks += 1;
        assert!(ticks < 200_000, "episode never ended");
        let c: Commands = ex.commands().clone();
        for (w, s) in sims.iter_mut().enumerate() {
            for k in 0..NSUB {
                if c.active[w] {
                    s.advance([c.mode[2 * w], c.mode[2 * w + 1]], [c.route[2 * w], c.route[2 * w + 1]], c.sync_object[w]);
                }
                let o = (w * NSUB + k) * NFIELD;
                s.write_row(&mut snap[o..o + NFIELD]);
            }
        }
        ex.step(&snap, [n, NSUB, NFIELD]).expect("step");
    }
    (ex.results(), ex.results_json(), ticks)
}

fn action<'a>(r: &'a WorldResult, skill: &str) -> &'a guidefetch_core::execute::ActionResult {
    r.actions.iter().find(|a| a.skill == skill).expect("action")
}

fn all_cases() -> Vec<Case> {
    vec![
        case("par_ok", "parallel", |_| {}),
        case("seq_ok", "sequential", |_| {}),
        case("no_close", "parallel", |p| p.gripper_closes = false),
        case("seq_no_close", "sequential", |p| p.gripper_closes = false),
        case("heavy", "parallel", |p| {
            p.lift_peak_m = 0.0;
            p.hold_retained_m = 0.0
        }),
        case("guider_lost", "parallel", |p| p.guider_overshoot_m = 5.0),
        case("pickup_timeout", "parallel", |p| p.pickup_progress_cap = 0.99),
        case("lift_29_9mm", "parallel", |p| p.lift_peak_m = 0.0299),
        case("lift_30_1mm", "parallel", |p| {
            p.lift_peak_m = 0.0301;
            p.hold_retained_m = 0.025
        }),
        case("tilt_16_9", "parallel", |p| p.hold_tilt_deg = 16.9),
        case("tilt_17_1", "parallel", |p| p.hold_tilt_deg = 17.1),
        case("contact_0_800", "parallel", |p| p.hold_contact_drop_frames = 40),
        case("contact_0_795", "parallel", |p| p.hold_contact_drop_frames = 41),
        case("final_contact_lost", "parallel", |p| p.hold_final_contact = false),
        case("retained_20_1mm", "sequential", |p| p.hold_retained_m = 0.0201),
        case("retained_19_9mm", "sequential", |p| p.hold_retained_m = 0.0199),
        case("separation_5_1mm", "parallel", |p| p.hold_separation_m = 0.0051),
        case("separation_4_9mm", "parallel", |p| p.hold_separation_m = 0.0049),
        case("gref_0_249", "parallel", |p| p.grasp_ref_offset_m = 0.249),
        case("gref_0_251", "parallel", |p| p.grasp_ref_offset_m = 0.251),
        case("arrival_0_199", "parallel", |p| p.guider_overshoot_m = 0.199),
        case("arrival_0_201", "parallel", |p| p.guider_overshoot_m = 0.201),
        case("tilt_and_gref", "parallel", |p| {
            p.hold_tilt_deg = 20.0;
            p.grasp_ref_offset_m = 0.3
        }),
    ]
}

fn by_name<'a>(cases: &[Case], results: &'a [WorldResult], name: &str) -> &'a WorldResult {
    &results[cases.iter().position(|c| c.name == name).expect("case")]
}

#[test]
fn scenarios_outcomes_and_gates() {
    let cases = all_cases();
    let (res, _, _) = run(&cases);
    let get = |n: &str| by_name(&cases, &res, n);

    // expected first failed gate per case (None = success)
    let expect: &[(&str, Option<&str>)] = &[
        ("par_ok", None),
        ("seq_ok", None),
        ("no_close", Some("grasp.bilateral_contact")),
        ("seq_no_close", Some("grasp.bilateral_contact")),
        ("heavy", Some("lift.peak_rise")),
        ("guider_lost", Some("navigate.timeout")),
        ("pickup_timeout", Some("move.timeout")),
        ("lift_29_9mm", Some("lift.peak_rise")),
        ("lift_30_1mm", None),
        ("tilt_16_9", None),
        ("tilt_17_1", Some("hold.tilt")),
        ("contact_0_800", None),
        ("contact_0_795", Some("hold.contact_fraction")),
        ("final_contact_lost", Some("hold.final_contact")),
        ("retained_20_1mm", None),
        ("retained_19_9mm", Some("hold.retained_rise")),
        ("separation_5_1mm", None),
        ("separation_4_9mm", Some("hold.separation")),
        ("gref_0_249", None),
        ("gref_0_251", Some("hold.grasp_reference")),
        ("arrival_0_199", None),
        ("arrival_0_201", Some("navigate.timeout")),
        ("tilt_and_gref", Some("hold.tilt")),
    ];
    for (name, gate) in expect {
        let r = get(name);
        assert_eq!(r.first_failed_gate.as_deref(), *gate, "{name}: {r:#?}");
        assert_eq!(r.success, gate.is_none(), "{name}");
        // makespan only for success, never a short time for failure
        assert_eq!(r.makespan_s.is_some(), gate.is_none(), "{name}");
        assert!(!r.active, "{name}");
    }
    assert_eq!(get("tilt_and_gref").failed_checks, vec!["hold.tilt", "hold.grasp_reference"]);
    // every recorded gate id is in the vocabulary; the ones these scenarios never reach are
    // covered by the unit tests of `execute` (or unreachable: grasp.timeout)
    let mut reached = Vec::new();
    for r in &res {
        for id in r.first_failed_gate.iter().chain(&r.failed_checks) {
            let g = Gate::from_id(id).unwrap_or_else(|| panic!("{id} is not a Gate"));
            if !reached.contains(&g) {
                reached.push(g);
            }
        }
    }
    let unreached: Vec<Gate> = Gate::ALL.into_iter().filter(|g| !reached.contains(g)).collect();
    assert_eq!(
        unreached,
        [Gate::GraspTimeout, Gate::CarryTimeout, Gate::EpisodeTimeout, Gate::PlanInvalid, Gate::SnapshotNonFinite]
    );
    assert_eq!(get("contact_0_800").lift.as_ref().and_then(|l| l.contact_fraction), Some(0.80));
    assert_eq!(get("contact_0_795").lift.as_ref().and_then(|l| l.contact_fraction), Some(0.795));
    let tilt = get("tilt_16_9").lift.as_ref().and_then(|l| l.max_tilt_deg).expect("tilt");
    assert!((tilt - 16.9).abs() < 1e-9);
}

#[test]
fn parallel_success_timing_and_terminals() {
    let cases = vec![case("par_ok", "parallel", |_| {})];
    let (res, _, _) = run(&cases);
    let r = &res[0];
    assert!(r.success, "{r:#?}");
    let t = r.terminal;
    assert!(t.b_visit && t.b_pickup && t.b_grasp && t.b_lift && t.b_retain && t.b_delivery);
    let nav = action(r, "navigate");
    let mv = action(r, "move");
    let grasp = action(r, "grasp");
    let carry = action(r, "carry");
    // both branches start at the first substep
    assert_eq!(nav.start_s, Some(0.0));
    assert_eq!(mv.start_s, Some(0.0));
    // guider: 8 m at 1 m/s, arrival 0.2 m early (within a tick of latency)
    let nav_end = nav.end_s.expect("nav end");
    assert!((7.8..7.8 + 0.03).contains(&nav_end), "{nav_end}");
    // successor released at the same substep
    assert_eq!(grasp.start_s, mv.end_s);
    assert_eq!(carry.start_s, grasp.end_s);
    // pickup needs the route complete (5 m), not just the arrival radius
    let mv_end = mv.end_s.expect("move end");
    assert!((5.0 - 1e-9..5.03).contains(&mv_end), "{mv_end}");
    // grasp phases: stage 1.5 + approach 2.0 + contact 0.2 + lift 1.5 + hold 1.0 (+ tick latencies)
    let g = grasp.end_s.expect("g") - grasp.start_s.expect("g");
    assert!((6.2..6.2 + 5.0 * 0.02).contains(&g), "{g}");
    // makespan = later of guider arrival and delivery (Eq. 5)
    assert_eq!(r.makespan_s, carry.end_s);
    assert!(r.makespan_s.expect("m") > nav_end);
    // hold window: exactly 200 frames under HOLD
    let lift = r.lift.as_ref().expect("lift");
    assert_eq!(r.hold_frames, 200);
    assert!((lift.peak_rise_m.expect("peak") - 0.070).abs() < 1e-12);
    assert!((lift.retained_rise_m.expect("ret") - 0.062).abs() < 1e-12);
    let hold_start = r.mode_transitions.iter().find(|m| m.robot == "fetcher" && m.mode == "HOLD").expect("hold").time_s;
    let held = grasp.end_s.expect("g") - hold_start;
    assert!(held >= 200.0 * DT - 1e-9 && held <= (200.0 + NSUB as f64) * DT, "{held}");
    // guider holds position (DONE) after arrival while retrieval continues
    let guider_done = r.mode_transitions.iter().find(|m| m.robot == "guider" && m.mode == "DONE").expect("done").time_s;
    assert_eq!(guider_done, nav_end);
    // paths: guider ~7.8 m on its route; fetcher start->pickup 5 m, pickup->final ~5 m
    let gp = r.paths_m.guider.expect("guider path");
    assert!((gp - 7.8).abs() < 0.05, "{gp}");
    assert!((r.segments_m.guider_start_final.expect("seg") - gp).abs() < 1e-9);
    assert!((r.segments_m.fetcher_start_pickup.expect("seg") - 5.0).abs() < 0.05);
    assert!(r.segments_m.fetcher_start_final.is_none() && r.segments_m.fetcher_final_pickup.is_none());
    assert!((r.paths_m.total - (gp + r.paths_m.fetcher)).abs() < 1e-12);
}

#[test]
fn sequential_success_parks_the_guider_and_is_slower() {
    let cases = vec![case("seq_ok", "sequential", |_| {}), case("par_ok", "parallel", |_| {})];
    let (res, _, _) = run(&cases);
    let (s, p) = (&res[0], &res[1]);
    assert!(s.success && p.success);
    assert!(s.paths_m.guider.is_none());
    assert!(s.mode_transitions.iter().all(|m| m.robot == "fetcher"));
    assert!(s.segments_m.fetcher_start_final.is_some() && s.segments_m.fetcher_final_pickup.is_some());
    assert!(s.segments_m.fetcher_start_pickup.is_none() && s.segments_m.guider_start_final.is_none());
    // Eq. 4 vs Eq. 5: the unloaded visit adds to the fetcher's chain
    assert!(s.makespan_s.expect("s") > p.makespan_s.expect("p") + 5.0);
    // actions end in plan order, each starting where the previous ended
    for w in s.actions.windows(2) {
        assert_eq!(w[1].start_s, w[0].end_s);
    }
}

#[test]
fn failures_leave_downstream_actions_unstarted() {
    let cases = all_cases();
    let (res, _, _) = run(&cases);
    let get = |n: &str| by_name(&cases, &res, n);

    // gripper never closes: grasp fails, carry never starts, no synchronization
    for name in ["no_close", "seq_no_close"] {
        let r = get(name);
        assert_eq!(action(r, "grasp").state, ActionState::Failed);
        let carry = action(r, "carry");
        assert_eq!(carry.state, ActionState::Pending);
        assert!(carry.start_s.is_none() && carry.end_s.is_none());
        assert!(r.terminal.b_pickup && !r.terminal.b_grasp && !r.terminal.b_delivery);
        assert!(r.lift.is_none());
        // grasp fails exactly close_timeout_s (300 frames) after CLOSE began (+ latency)
        let close = r.mode_transitions.iter().find(|m| m.mode == "CLOSE").expect("close").time_s;
        let d = action(r, "grasp").end_s.expect("end") - close;
        assert!(d >= 1.5 - 1e-9 && d <= 1.5 + NSUB as f64 * DT, "{d}");
    }
    assert_eq!(get("no_close").failed_action.as_deref(), Some("par-2-fetcher-grasp"));

    // heavy object: contact but no rise
    let r = get("heavy");
    assert!(r.terminal.b_grasp && !r.terminal.b_lift && !r.terminal.b_retain);
    assert_eq!(action(r, "carry").state, ActionState::Pending);
    let l = r.lift.as_ref().expect("lift");
    assert!(l.peak_rise_m.expect("peak").abs() < 1e-12 && l.retained_rise_m.is_none());

    // guider never arrives: delivery succeeds, mission still fails at the navigate timeout
    let r = get("guider_lost");
    assert!(r.terminal.b_delivery && !r.terminal.b_visit);
    assert_eq!(action(r, "carry").state, ActionState::Succeeded);
    let nav = action(r, "navigate");
    assert_eq!(nav.state, ActionState::Failed);
    let end = nav.end_s.expect("end");
    assert!((40.0..40.0 + DT * 1.5).contains(&end), "{end}");
    assert!(r.makespan_s.is_none());
    assert_eq!(r.failed_checks, vec!["navigate.timeout"]);

    // pickup timeout: grasp and carry never start; the guider had already arrived
    let r = get("pickup_timeout");
    assert!(r.terminal.b_visit && !r.terminal.b_pickup);
    for skill in ["grasp", "carry"] {
        let a = action(r, skill);
        assert_eq!(a.state, ActionState::Pending);
        assert!(a.start_s.is_none());
    }
}

#[test]
fn recorded_action_order_is_a_topological_order_of_the_dag() {
    let cases = all_cases();
    let (res, _, _) = run(&cases);
    for (c, r) in cases.iter().zip(&res) {
        let plan: serde_json::Value = serde_json::from_str(if c.schedule == "parallel" { PAR } else { SEQ }).expect("plan");
        let deps_of = |id: &str| -> Vec<String> {
            plan["actions"]
                .as_array()
                .expect("actions")
                .iter()
                .find(|a| a["id"] == id)
                .expect("id")["deps"]
                .as_array()
                .expect("deps")
                .iter()
                .map(|d| d.as_str().expect("str").to_string())
                .collect()
        };
        let mut started: Vec<_> = r.actions.iter().filter(|a| a.start_s.is_some()).collect();
        started.sort_by(|a, b| a.start_s.partial_cmp(&b.start_s).expect("finite"));
        let failure_time = r.actions.iter().filter(|a| a.state == ActionState::Failed).filter_map(|a| a.end_s).next();
        for (i, a) in started.iter().enumerate() {
            for d in deps_of(&a.id) {
                // every dependency succeeded and ended no later than this start, and appears earlier
                let j = started.iter().position(|b| b.id == d).unwrap_or_else(|| panic!("{}: dep {d} of {} never started", c.name, a.id));
                assert!(j < i || started[j].start_s == a.start_s && j != i, "{}: order", c.name);
                assert_eq!(started[j].state, ActionState::Succeeded, "{}: {}", c.name, a.id);
                assert!(started[j].end_s.expect("end") <= a.start_s.expect("start"), "{}", c.name);
            }
            if let Some(tf) = failure_time {
                assert!(a.start_s.expect("s") <= tf, "{}: {} started after the failure", c.name, a.id);
            }
        }
        for a in r.actions.iter().filter(|a| a.start_s.is_none()) {
            assert_eq!(a.state, ActionState::Pending, "{}", c.name);
            assert!(
                deps_of(&a.id).iter().any(|d| r.actions.iter().any(|b| &b.id == d && b.state != ActionState::Succeeded)),
                "{}: {} unstarted although its dependencies succeeded",
                c.name,
                a.id
            );
        }
    }
}

#[test]
fn same_inputs_give_identical_results_json() {
    let cases = all_cases();
    let (_, a, ticks_a) = run(&cases);
    let (_, b, ticks_b) = run(&cases);
    assert_eq!(ticks_a, ticks_b);
    assert_eq!(a, b);
    // a world's result does not depend on its neighbours in the batch
    let single = vec![case("tilt_17_1", "parallel", |p| p.hold_tilt_deg = 17.1)];
    let (_, s, _) = run(&single);
    let i = cases.iter().position(|c| c.name == "tilt_17_1").expect("case");
    assert_eq!(s[0].replace("\"world\":0", ""), a[i].replace(&format!("\"world\":{i}"), ""));
}

#[test]
#[ignore = "prints one results JSON for inspection"]
fn print_example_results() {
    let (_, j, _) = run(&[case("par_ok", "parallel", |_| {}), case("no_close", "sequential", |p| p.gripper_closes = false)]);
    for s in j {
        println!("{s}");
    }
}

#[test]
fn results_sections_read_as_run_record_types() {
    use guidefetch_core::record::{ActionRecord, LiftMeasurements, PathsM, SegmentsM, Terminal};
    let (_, j, _) = run(&all_cases());
    for s in j {
        let v: serde_json::Value = serde_json::from_str(&s).expect("json");
        let _: Vec<ActionRecord> = serde_json::from_value(v["actions"].clone()).expect("actions");
        let _: Terminal = serde_json::from_value(v["terminal"].clone()).expect("terminal");
        let _: Option<LiftMeasurements> = serde_json::from_value(v["lift"].clone()).expect("lift");
        let _: PathsM = serde_json::from_value(v["paths_m"].clone()).expect("paths");
        let _: SegmentsM = serde_json::from_value(v["segments_m"].clone()).expect("segments");
    }
}
