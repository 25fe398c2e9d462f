//! Terminal predicates and gate measurements (paper §3, §4.3–4.4), as pure functions.
//!
//! Scalar predicates are what the executor calls per world and substep; the `*_mask` forms apply
//! the same predicate over struct-of-arrays slices (one element per world). The hold window is an
//! accumulator fed one frame at a time; its verdict lists every failed check in a fixed order.
use serde::Serialize;

use crate::config::{GateConfig, CONTACT_ON_MIN, ROUTE_COMPLETE_EPS};

/// Planar distance between a root position and a route's final waypoint.
#[inline]
pub fn planar_distance_m(x: f64, y: f64, end_x: f64, end_y: f64) -> f64 {
    // plain sqrt: distances here are metres, far from hypot's overflow range, and it is much faster
    let (dx, dy) = (x - end_x, y - end_y);
    (dx * dx + dy * dy).sqrt()
}

/// Arrival: root xy within `radius_m` of the final waypoint (inclusive). NaN never arrives.
#[inline]
pub fn arrived(x: f64, y: f64, end_x: f64, end_y: f64, radius_m: f64) -> bool {
    planar_distance_m(x, y, end_x, end_y) <= radius_m
}

/// Route complete: progress along the commanded route has reached 1.
#[inline]
pub fn route_complete(progress: f64) -> bool {
    progress >= 1.0 - ROUTE_COMPLETE_EPS
}

/// Bilateral contact: the gripper's fixed stator jaw and its moving jaw both touch the object.
#[inline]
pub fn bilateral_contact(stator: f64, jaw: f64) -> bool {
    stator > CONTACT_ON_MIN && jaw > CONTACT_ON_MIN
}

/// Object rise over its z at grasp start.
#[inline]
pub fn rise_m(object_z: f64, z0: f64) -> f64 {
    object_z - z0
}

/// Angle in degrees between the object body z-axis and world z, from a (not necessarily unit)
/// quaternion (w, x, y, z). With a² = w²+z², b² = x²+y²: cos θ = (a²−b²)/(a²+b²), so θ = 2·atan2(b, a),
/// which stays accurate near 0° where acos would not.
#[inline]
pub fn tilt_deg(qw: f64, qx: f64, qy: f64, qz: f64) -> f64 {
    let a = qw.hypot(qz);
    let b = qx.hypot(qy);
    (2.0 * b.atan2(a)).to_degrees()
}

/// Euclidean distance between two 3-D points (grasp reference vs end-effector origin).
#[inline]
pub fn distance3_m(a: [f64; 3], b: [f64; 3]) -> f64 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    (dx * dx + dy * dy + dz * dz).sqrt()
}

/// Lift gate: peak rise reaches the minimum.
#[inline]
pub fn lift_passes(peak_rise_m: f64, cfg: &GateConfig) -> bool {
    peak_rise_m >= cfg.lift_min_m
}

/// Delivery: fetcher arrived at the final waypoint with the object synchronized and the grasp
/// reference still within the consistency bound.
#[inline]
pub fn delivered(arrived_final: bool, sync_object: bool, grasp_ref_distance_m: f64, cfg: &GateConfig) -> bool {
    arrived_final && sync_object && grasp_ref_distance_m <= cfg.grasp_ref_distance_max_m
}

/// `arrived` over worlds: `out[w] = arrived(xs[w], ys[w], end_xy[2w], end_xy[2w+1], radius_m)`.
pub fn arrived_mask(xs: &[f64], ys: &[f64], end_xy: &[f64], radius_m: f64, out: &mut [bool]) {
    for (w, o) in out.iter_mut().enumerate() {
        *o = arrived(xs[w], ys[w], end_xy[2 * w], end_xy[2 * w + 1], radius_m);
    }
}

/// `bilateral_contact` over worlds.
pub fn bilateral_contact_mask(left: &[f64], right: &[f64], out: &mut [bool]) {
    for (w, o) in out.iter_mut().enumerate() {
        *o = bilateral_contact(left[w], right[w]);
    }
}

/// `tilt_deg` over worlds, quaternions as four component slices.
pub fn tilt_deg_batch(qw: &[f64], qx: &[f64], qy: &[f64], qz: &[f64], out: &mut [f64]) {
    for (w, o) in out.iter_mut().enumerate() {
        *o = tilt_deg(qw[w], qx[w], qy[w], qz[w]);
    }
}

/// Every gate id an episode can fail with (`first_failed_gate`, `failed_checks` of results and run
/// records). The one list of the vocabulary: the executor records only these, and the bindings
/// export [`Gate::ALL`]'s ids to Python as `_core.GATES`. Ids are stable; records refer to them.
///
/// ```
/// use guidefetch_core::gates::Gate;
/// assert_eq!(Gate::HoldTilt.id(), "hold.tilt");
/// assert_eq!(Gate::from_id("lift.peak_rise"), Some(Gate::LiftPeakRise));
/// assert!(Gate::ALL.iter().all(|g| Gate::from_id(g.id()) == Some(*g)));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Gate {
    /// `navigate.timeout`: the guider did not arrive within `arrival_radius_m` of the final
    /// waypoint within `navigate_timeout_s` of the action start (paper §4.3 arrival predicate).
    NavigateTimeout,
    /// `move.timeout`: a fetcher move did not arrive within `move_timeout_s` (arrival within
    /// `arrival_radius_m`; to the pickup station also route progress complete).
    MoveTimeout,
    /// `grasp.bilateral_contact`: no frame of the CLOSE window (`close_timeout_s`) had contact on
    /// both gripper pads (paper §4.3 contact gate).
    GraspBilateralContact,
    /// `grasp.timeout`: a grasp ran past its action timeout. Not reachable with the current
    /// config: a grasp is bounded by its own phase windows (`stage_s`, `approach_s`,
    /// `close_timeout_s`, `lift_s`, `hold_s`), so its action timeout is infinite.
    GraspTimeout,
    /// `lift.peak_rise`: the peak object rise over the LIFT phase (`lift_s`), from the object z at
    /// grasp start, stayed below `lift_min_m` (paper §4.3 lift gate).
    LiftPeakRise,
    /// `hold.retained_rise`: object rise at the final hold frame below `retained_rise_min_m`
    /// (paper §4.4 retention window, `hold_s`).
    HoldRetainedRise,
    /// `hold.contact_fraction`: fraction of hold frames with bilateral contact below
    /// `hold_contact_fraction_min`.
    HoldContactFraction,
    /// `hold.final_contact`: no bilateral contact at the final hold frame.
    HoldFinalContact,
    /// `hold.separation`: minimum object–support separation over the hold window below
    /// `separation_min_m` (the object rests on the support instead of the gripper).
    HoldSeparation,
    /// `hold.tilt`: maximum object tilt from world z over the hold window above `tilt_max_deg`.
    HoldTilt,
    /// `hold.grasp_reference`: maximum distance from the registered grasp reference to the
    /// end-effector origin over the hold window above `grasp_ref_distance_max_m`.
    HoldGraspReference,
    /// `carry.timeout`: the carry did not deliver (arrival at the final waypoint with the object
    /// synchronized and within `grasp_ref_distance_max_m`) within `carry_timeout_s`.
    CarryTimeout,
    /// `episode.timeout`: the whole episode passed `episode_timeout_s` (from the end of
    /// stabilization) before every action succeeded.
    EpisodeTimeout,
    /// `plan.invalid`: no valid plan (paper §4.1 validator or the executor's `execute.*` rules);
    /// the world is never simulated and still counts in every denominator.
    PlanInvalid,
    /// `snapshot.non_finite`: a NaN or infinity in a snapshot row; the world ends at that substep,
    /// its running actions fail, and no non-finite value enters a measurement.
    SnapshotNonFinite,
}

impl Gate {
    /// Every gate, in mission order (the order of `_core.GATES`).
    pub const ALL: [Gate; 15] = [
        Gate::NavigateTimeout,
        Gate::MoveTimeout,
        Gate::GraspBilateralContact,
        Gate::GraspTimeout,
        Gate::LiftPeakRise,
        Gate::HoldRetainedRise,
        Gate::HoldContactFraction,
        Gate::HoldFinalContact,
        Gate::HoldSeparation,
        Gate::HoldTilt,
        Gate::HoldGraspReference,
        Gate::CarryTimeout,
        Gate::EpisodeTimeout,
        Gate::PlanInvalid,
        Gate::SnapshotNonFinite,
    ];

    /// The stable id written into results and run records.
    pub const fn id(self) -> &'static str {
        match self {
            Gate::NavigateTimeout => "navigate.timeout",
            Gate::MoveTimeout => "move.timeout",
            Gate::GraspBilateralContact => "grasp.bilateral_contact",
            Gate::GraspTimeout => "grasp.timeout",
            Gate::LiftPeakRise => "lift.peak_rise",
            Gate::HoldRetainedRise => "hold.retained_rise",
            Gate::HoldContactFraction => "hold.contact_fraction",
            Gate::HoldFinalContact => "hold.final_contact",
            Gate::HoldSeparation => "hold.separation",
            Gate::HoldTilt => "hold.tilt",
            Gate::HoldGraspReference => "hold.grasp_reference",
            Gate::CarryTimeout => "carry.timeout",
            Gate::EpisodeTimeout => "episode.timeout",
            Gate::PlanInvalid => "plan.invalid",
            Gate::SnapshotNonFinite => "snapshot.non_finite",
        }
    }

    /// The gate with this id, if any.
    pub fn from_id(id: &str) -> Option<Gate> {
        Gate::ALL.into_iter().find(|g| g.id() == id)
    }
}

impl std::fmt::Display for Gate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.id())
    }
}

/// Hold-window checks in their fixed precedence order (the first failed one is the episode's
/// first failed gate).
pub const HOLD_CHECKS: [Gate; 6] = [
    Gate::HoldRetainedRise,
    Gate::HoldContactFraction,
    Gate::HoldFinalContact,
    Gate::HoldSeparation,
    Gate::HoldTilt,
    Gate::HoldGraspReference,
];

/// Running measurements over the hold window (one `push` per physics frame under HOLD).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HoldWindow {
    pub frames: u32,
    pub contact_frames: u32,
    pub final_contact: bool,
    /// Rise at the most recent (after the window: final) frame.
    pub retained_rise_m: f64,
    pub min_separation_m: f64,
    pub max_tilt_deg: f64,
    pub max_grasp_ref_distance_m: f64,
}

impl Default for HoldWindow {
    fn default() -> Self {
        Self {
            frames: 0,
            contact_frames: 0,
            final_contact: false,
            retained_rise_m: f64::NAN,
            min_separation_m: f64::INFINITY,
            max_tilt_deg: f64::NEG_INFINITY,
            max_grasp_ref_distance_m: f64::NEG_INFINITY,
        }
    }
}

impl HoldWindow {
    #[inline]
    pub fn push(&mut self, contact: bool, rise_m: f64, separation_m: f64, tilt_deg: f64, grasp_ref_distance_m: f64) {
        self.frames += 1;
        self.contact_frames += u32::from(contact);
        self.final_contact = contact;
        self.retained_rise_m = rise_m;
        // NaN measurements must fail, so they poison the extrema instead of being skipped by min/max.
        self.min_separation_m = if separation_m.is_nan() { f64::NAN } else { self.min_separation_m.min(separation_m) };
        self.max_tilt_deg = if tilt_deg.is_nan() { f64::NAN } else { self.max_tilt_deg.max(tilt_deg) };
        self.max_grasp_ref_distance_m = if grasp_ref_distance_m.is_nan() {
            f64::NAN
        } else {
            self.max_grasp_ref_distance_m.max(grasp_ref_distance_m)
        };
    }

    pub fn contact_fraction(&self) -> f64 {
        if self.frames == 0 {
            0.0
        } else {
            f64::from(self.contact_frames) / f64::from(self.frames)
        }
    }

    /// Every failed check, as a bit set over `HOLD_CHECKS` (bit i = check i failed).
    /// Comparisons are written so that NaN fails.
    pub fn verdict(&self, cfg: &GateConfig) -> HoldVerdict {
        let ok = [
            self.retained_rise_m >= cfg.retained_rise_min_m,
            self.frames > 0 && self.contact_fraction() >= cfg.hold_contact_fraction_min,
            self.final_contact,
            self.min_separation_m >= cfg.separation_min_m,
            self.max_tilt_deg <= cfg.tilt_max_deg,
            self.max_grasp_ref_distance_m <= cfg.grasp_ref_distance_max_m,
        ];
        let mut bits = 0u8;
        for (i, passed) in ok.iter().enumerate() {
            if !passed {
                bits |= 1 << i;
            }
        }
        HoldVerdict(bits)
    }
}

/// Failed hold checks as a bit set in `HOLD_CHECKS` order (no allocation on the hot path).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HoldVerdict(pub u8);

impl HoldVerdict {
    pub fn passed(self) -> bool {
        self.0 == 0
    }
    /// Failed checks in precedence order.
    pub fn failed(self) -> impl Iterator<Item = Gate> {
        HOLD_CHECKS.into_iter().enumerate().filter(move |(i, _)| self.0 & (1 << i) != 0).map(|(_, g)| g)
    }
    pub fn first_failed(self) -> Option<Gate> {
        self.failed().next()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> GateConfig {
        GateConfig::default()
    }

    /// A hold window of `n` frames, `contact` of them with contact (the last one per `final_contact`),
    /// other measurements constant.
    fn window(n: u32, contact: u32, final_contact: bool, rise: f64, sep: f64, tilt: f64, gref: f64) -> HoldWindow {
        let mut h = HoldWindow::default();
        // the first `early` frames carry contact; the final frame's contact is as requested
        let early = contact - u32::from(final_contact);
        assert!(early < n, "test helper: too many contact frames");
        for i in 0..n {
            let c = if i == n - 1 { final_contact } else { i < early };
            h.push(c, rise, sep, tilt, gref);
        }
        assert_eq!(h.contact_frames, contact, "test helper placed contacts wrongly");
        h
    }

    fn tilt_quat(deg: f64) -> (f64, f64, f64, f64) {
        let h = deg.to_radians() / 2.0;
        (h.cos(), h.sin() * 0.6, h.sin() * 0.8, 0.0)
    }

    #[test]
    fn arrival_both_sides_of_radius() {
        let r = cfg().arrival_radius_m;
        assert!(arrived(1.0 + 0.199, 2.0, 1.0, 2.0, r));
        assert!(arrived(0.0, 0.20, 0.0, 0.0, r)); // inclusive at exactly the radius
        assert!(!arrived(1.0 + 0.201, 2.0, 1.0, 2.0, r));
        assert!(!arrived(f64::NAN, 2.0, 1.0, 2.0, r));
        let mut out = [false; 2];
        arrived_mask(&[0.1, 0.3], &[0.0, 0.0], &[0.0, 0.0, 0.0, 0.0], r, &mut out);
        assert_eq!(out, [true, false]);
    }

    #[test]
    fn route_complete_threshold() {
        assert!(route_complete(1.0));
        assert!(route_complete(1.0 - 1e-10));
        assert!(!route_complete(1.0 - 1e-8));
        assert!(!route_complete(0.5));
    }

    #[test]
    fn bilateral_needs_both_pads() {
        assert!(bilateral_contact(1.0, 1.0));
        assert!(!bilateral_contact(1.0, 0.0));
        assert!(!bilateral_contact(0.0, 1.0));
        let mut out = [false; 3];
        bilateral_contact_mask(&[1.0, 1.0, 0.0], &[1.0, 0.0, 0.0], &mut out);
        assert_eq!(out, [true, false, false]);
    }

    #[test]
    fn lift_both_sides_of_30mm() {
        assert!(!lift_passes(rise_m(0.5299, 0.5), &cfg()));
        assert!(lift_passes(rise_m(0.5301, 0.5), &cfg()));
        assert!(lift_passes(0.030, &cfg()));
    }

    #[test]
    fn tilt_from_quaternion() {
        assert!(tilt_deg(1.0, 0.0, 0.0, 0.0).abs() < 1e-12);
        // yaw does not tilt
        let yaw = 0.7f64;
        assert!(tilt_deg((yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()).abs() < 1e-12);
        for deg in [5.0, 16.9, 17.0, 17.1, 90.0, 180.0] {
            let (w, x, y, z) = tilt_quat(deg);
            assert!((tilt_deg(w, x, y, z) - deg).abs() < 1e-9, "{deg}");
            // scale invariance (unnormalized quaternion)
            assert!((tilt_deg(2.0 * w, 2.0 * x, 2.0 * y, 2.0 * z) - deg).abs() < 1e-9);
        }
        let mut out = [0.0; 1];
        let (w, x, y, z) = tilt_quat(16.9);
        tilt_deg_batch(&[w], &[x], &[y], &[z], &mut out);
        assert!((out[0] - 16.9).abs() < 1e-9);
    }

    #[test]
    fn delivery_needs_arrival_sync_and_grasp_reference() {
        let c = cfg();
        assert!(delivered(true, true, 0.249, &c));
        assert!(!delivered(true, true, 0.251, &c));
        assert!(!delivered(true, false, 0.1, &c));
        assert!(!delivered(false, true, 0.1, &c));
    }

    const GOOD: (f64, f64, f64, f64) = (0.060, 0.010, 10.0, 0.10);

    #[test]
    fn hold_window_nominal_passes() {
        let (rise, sep, tilt, gref) = GOOD;
        let h = window(200, 200, true, rise, sep, tilt, gref);
        assert!(h.verdict(&cfg()).passed());
        assert_eq!(h.contact_fraction(), 1.0);
    }

    #[test]
    fn hold_each_threshold_both_sides() {
        let c = cfg();
        let (rise, sep, tilt, gref) = GOOD;
        let first = |h: HoldWindow| h.verdict(&c).first_failed();
        // retained rise 20 mm
        assert_eq!(first(window(200, 200, true, 0.0201, sep, tilt, gref)), None);
        assert_eq!(first(window(200, 200, true, 0.0199, sep, tilt, gref)), Some(Gate::HoldRetainedRise));
        // contact fraction 0.80 (160/200) passes, 0.795 (159/200) fails
        assert_eq!(first(window(200, 160, true, rise, sep, tilt, gref)), None);
        assert_eq!(first(window(200, 159, true, rise, sep, tilt, gref)), Some(Gate::HoldContactFraction));
        // final frame contact
        assert_eq!(first(window(200, 199, false, rise, sep, tilt, gref)), Some(Gate::HoldFinalContact));
        // separation 5 mm
        assert_eq!(first(window(200, 200, true, rise, 0.0051, tilt, gref)), None);
        assert_eq!(first(window(200, 200, true, rise, 0.0049, tilt, gref)), Some(Gate::HoldSeparation));
        // tilt 17 deg
        assert_eq!(first(window(200, 200, true, rise, sep, 16.9, gref)), None);
        assert_eq!(first(window(200, 200, true, rise, sep, 17.1, gref)), Some(Gate::HoldTilt));
        // grasp reference 0.25 m
        assert_eq!(first(window(200, 200, true, rise, sep, tilt, 0.249)), None);
        assert_eq!(first(window(200, 200, true, rise, sep, tilt, 0.251)), Some(Gate::HoldGraspReference));
    }

    #[test]
    fn hold_extrema_track_the_worst_frame() {
        let c = cfg();
        let mut h = HoldWindow::default();
        for i in 0..200 {
            let spike = i == 57;
            h.push(true, 0.06, if spike { 0.001 } else { 0.01 }, if spike { 20.0 } else { 3.0 }, 0.1);
        }
        assert_eq!(h.min_separation_m, 0.001);
        assert_eq!(h.max_tilt_deg, 20.0);
        let failed: Vec<_> = h.verdict(&c).failed().collect();
        assert_eq!(failed, vec![Gate::HoldSeparation, Gate::HoldTilt]);
    }

    #[test]
    fn hold_lists_all_failures_in_precedence_order() {
        let h = window(200, 100, false, 0.0, 0.0, 30.0, 0.5);
        let failed: Vec<_> = h.verdict(&cfg()).failed().collect();
        assert_eq!(failed, HOLD_CHECKS.to_vec());
    }

    #[test]
    fn gate_ids_are_the_record_vocabulary() {
        // the ids records carry; changing one breaks every record reader
        let ids: Vec<&str> = Gate::ALL.iter().map(|g| g.id()).collect();
        assert_eq!(
            ids,
            [
                "navigate.timeout",
                "move.timeout",
                "grasp.bilateral_contact",
                "grasp.timeout",
                "lift.peak_rise",
                "hold.retained_rise",
                "hold.contact_fraction",
                "hold.final_contact",
                "hold.separation",
                "hold.tilt",
                "hold.grasp_reference",
                "carry.timeout",
                "episode.timeout",
                "plan.invalid",
                "snapshot.non_finite",
            ]
        );
        for (i, g) in Gate::ALL.iter().enumerate() {
            assert_eq!(Gate::from_id(g.id()), Some(*g));
            assert!(!Gate::ALL[..i].contains(g), "{g} listed twice");
            assert_eq!(g.to_string(), g.id());
        }
        assert!(HOLD_CHECKS.iter().all(|g| Gate::ALL.contains(g) && g.id().starts_with("hold.")));
        assert_eq!(Gate::from_id("hold"), None);
    }

    #[test]
    fn nan_measurements_fail() {
        let mut h = HoldWindow::default();
        for _ in 0..10 {
            h.push(true, 0.06, f64::NAN, 1.0, 0.1);
        }
        assert_eq!(h.verdict(&cfg()).first_failed(), Some(Gate::HoldSeparation));
        assert!(!HoldWindow::default().verdict(&cfg()).passed());
    }
}
