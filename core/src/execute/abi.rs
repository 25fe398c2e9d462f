//! The snapshot / route / mode ABI shared with the simulators: snapshot columns and their indices,
//! route ids, robot columns, mode codes, and the schema's skill vocabulary. Everything here is
//! exported to Python by the bindings (`SNAPSHOT_FIELDS`, `NFIELD`, `ROUTES`, `NROUTE`, `ROBOTS`,
//! `MODES`, `SKILLS`); the order of each list is part of the contract.

/// Snapshot field columns, in order (exported to Python as `SNAPSHOT_FIELDS`).
pub const SNAPSHOT_FIELDS: [&str; NFIELD] = [
    "time_s",
    "guider_x",
    "guider_y",
    "fetcher_x",
    "fetcher_y",
    "guider_route_progress",
    "fetcher_route_progress",
    "stator_contact",
    "jaw_contact",
    "object_x",
    "object_y",
    "object_z",
    "object_qw",
    "object_qx",
    "object_qy",
    "object_qz",
    "separation_m",
    "ee_x",
    "ee_y",
    "ee_z",
    "grasp_ref_x",
    "grasp_ref_y",
    "grasp_ref_z",
];
pub const NFIELD: usize = 23;

/// Column indices into one snapshot row.
pub mod field {
    pub const TIME_S: usize = 0;
    /// Root x of robot r is at `ROOT_X[r]`, y at `ROOT_X[r] + 1`.
    pub const ROOT_X: [usize; 2] = [1, 3];
    /// Route progress of robot r.
    pub const ROUTE_PROGRESS: [usize; 2] = [5, 6];
    pub const STATOR_CONTACT: usize = 7;
    pub const JAW_CONTACT: usize = 8;
    pub const OBJECT_X: usize = 9;
    pub const OBJECT_Z: usize = 11;
    pub const OBJECT_QW: usize = 12;
    pub const SEPARATION_M: usize = 16;
    pub const EE_X: usize = 17;
    pub const GRASP_REF_X: usize = 20;
}

/// Route enumeration (index = route id).
pub const ROUTES: [&str; NROUTE] = [
    "guider.start_final",
    "fetcher.start_final",
    "fetcher.final_pickup",
    "fetcher.start_pickup",
    "fetcher.pickup_final",
];
pub const NROUTE: usize = 5;

/// Robot index = column of the `mode` / `route` command arrays.
pub const ROBOTS: [&str; NROBOT] = ["guider", "fetcher"];
pub const NROBOT: usize = 2;

/// Robot modes (command codes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i32)]
pub enum Mode {
    Idle = 0,
    Navigate = 1,
    Move = 2,
    Stage = 3,
    Approach = 4,
    Close = 5,
    Lift = 6,
    Hold = 7,
    Carry = 8,
    Parked = 9,
    Done = 10,
}

/// Mode names by code (exported to Python as `MODES`).
pub const MODES: [&str; 11] =
    ["IDLE", "NAVIGATE", "MOVE", "STAGE", "APPROACH", "CLOSE", "LIFT", "HOLD", "CARRY", "PARKED", "DONE"];

impl Mode {
    pub fn name(self) -> &'static str {
        MODES[self as usize]
    }
}

/// The four skills of the plan schema, in schema order (exported to Python as `SKILLS`). Their ids
/// are the canonical skill ids of the registry's `skills.json` (checked by a test).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Skill {
    /// Guide the person to a station (guider).
    Navigate,
    /// Drive to a station without guiding (fetcher).
    Move,
    /// Stage, approach, close, lift and hold the task object (fetcher).
    Grasp,
    /// Carry the grasped object to the final station (fetcher).
    Carry,
}

/// Skill ids by [`Skill`] order.
pub const SKILLS: [&str; 4] = [Skill::Navigate.id(), Skill::Move.id(), Skill::Grasp.id(), Skill::Carry.id()];

impl Skill {
    pub const ALL: [Skill; 4] = [Skill::Navigate, Skill::Move, Skill::Grasp, Skill::Carry];

    pub const fn id(self) -> &'static str {
        match self {
            Skill::Navigate => "navigate",
            Skill::Move => "move",
            Skill::Grasp => "grasp",
            Skill::Carry => "carry",
        }
    }

    /// The skill with this canonical id (no alias resolution: plans reach the executor normalized).
    pub fn from_id(id: &str) -> Option<Skill> {
        Skill::ALL.into_iter().find(|s| s.id() == id)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Station {
    Start,
    Pickup,
    Final,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Target {
    Pickup,
    Final,
    Object,
}

/// Route id for a robot moving between stations, if the registry has that route.
pub(super) fn route_for(robot: usize, from: Station, to: Station) -> Option<usize> {
    match (robot, from, to) {
        (0, Station::Start, Station::Final) => Some(0),
        (1, Station::Start, Station::Final) => Some(1),
        (1, Station::Final, Station::Pickup) => Some(2),
        (1, Station::Start, Station::Pickup) => Some(3),
        (1, Station::Pickup, Station::Final) => Some(4),
        _ => None,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests: a failed unwrap is the failure report
mod tests {
    use super::*;
    use crate::registry::{Registry, SCENES};

    #[test]
    fn lists_match_their_counts_and_enums() {
        assert_eq!(SNAPSHOT_FIELDS.len(), NFIELD);
        assert_eq!(SNAPSHOT_FIELDS[field::TIME_S], "time_s");
        assert_eq!(SNAPSHOT_FIELDS[field::GRASP_REF_X], "grasp_ref_x");
        assert_eq!(SNAPSHOT_FIELDS[field::EE_X], "ee_x");
        assert_eq!(SNAPSHOT_FIELDS[field::SEPARATION_M], "separation_m");
        assert_eq!(SNAPSHOT_FIELDS[field::OBJECT_QW], "object_qw");
        assert_eq!(SNAPSHOT_FIELDS[field::ROOT_X[1]], "fetcher_x");
        assert_eq!(SNAPSHOT_FIELDS[field::ROUTE_PROGRESS[0]], "guider_route_progress");
        for (i, m) in MODES.iter().enumerate() {
            assert!(m.chars().all(|c| c.is_ascii_uppercase()), "{m}");
            assert!(!MODES[..i].contains(m));
        }
        assert_eq!(Mode::Done.name(), "DONE");
        assert_eq!(MODES.len(), Mode::Done as usize + 1);
        for (r, robot) in ROBOTS.iter().enumerate() {
            for (id, route) in ROUTES.iter().enumerate() {
                if route.starts_with(&format!("{robot}.")) {
                    continue;
                }
                for from in [Station::Start, Station::Pickup, Station::Final] {
                    for to in [Station::Start, Station::Pickup, Station::Final] {
                        assert_ne!(route_for(r, from, to), Some(id), "{robot} on {route}");
                    }
                }
            }
        }
    }

    #[test]
    fn skills_are_the_registry_vocabulary() {
        for scene in SCENES {
            let reg = Registry::get(scene).unwrap();
            let ids: Vec<&str> = reg.skills.iter().map(|s| s.id.as_str()).collect();
            assert_eq!(ids, SKILLS, "{scene}");
        }
        for s in Skill::ALL {
            assert_eq!(Skill::from_id(s.id()), Some(s));
        }
        assert_eq!(Skill::from_id("Navigate"), None);
    }
}
