//! The kinematic phases of a mission, run by the core: a world's control ticks outside its
//! manipulation window, from the executor's commands to the next commands, with no physics and no
//! host round trip per tick (the `jump` stepping mode, `sim/backends/stepping.py`).
//!
//! Outside the window every snapshot row is kinematic (module doc of `stepping.py`): both roots
//! follow their routes ([`crate::transport::advance_world`]), the end effector (and, once
//! synchronized, the cup) moves rigidly with the fetcher's root from the world's anchor row
//! ([`crate::transport::rigid_rows_world`]), and the scripted gait's phase advances with the
//! distance travelled. [`run_to_window`] repeats, per world, exactly the tick the Python backends
//! run under `event` stepping (transport, gait phase, clock, rows, [`Executor::step_world_rows`])
//! until the world's next event: its fetcher enters a window mode, or the world ends. Each world's
//! rows depend only on its own state, so a world run to its event here has the same records as
//! one ticked in lockstep with the batch, bit for bit (`tests/test_jump_stepping.py`).
//!
//! The event time is not solved in closed form: a kinematic tick costs the core a few
//! microseconds a world, and repeating the ticks keeps every per-substep quantity the gates and records
//! read (paths, arrival substeps, mode-transition times) the same as under `event`.

use crate::error::{Error, Result};
use crate::execute::{Executor, NFIELD, NROBOT};
use crate::transport::{advance_world, rigid_rows_world, RouteTable, TransportParams, TransportState};

/// The gait phase of both robot roles, `(nworld,)` each, in radians in `[0, 2 pi)`, advanced by
/// `2 pi * step / stride_m` per tick where `step` is the root's displacement over the tick
/// (`sim/control/controllers.ScriptedGait.targets`).
#[derive(Debug)]
pub struct GaitPhase<'a> {
    pub phase: [&'a mut [f64]; NROBOT],
    pub stride_m: f64,
}

/// Everything of a batch's kinematic state that the run reads and advances.
#[derive(Debug)]
pub struct KinematicWorlds<'a> {
    /// The route table, shared by both robot roles.
    pub table: RouteTable<'a>,
    /// Per robot role (guider, fetcher).
    pub params: [TransportParams; NROBOT],
    pub transport: [TransportState<'a>; NROBOT],
    pub gait: GaitPhase<'a>,
    /// `(nworld, NFIELD)`: each world's last simulated row, taken at fetcher heading `anchor_yaw`.
    pub anchor: &'a [f64],
    pub anchor_yaw: &'a [f64],
    /// `(nworld,)` each world's mission clock (the time of its last substep).
    pub time_s: &'a mut [f64],
    /// Mode codes in which a robot's root moves along its route.
    pub moving_modes: &'a [i32],
    /// `window[mode]`: the fetcher's mode is in the manipulation window.
    pub window: &'a [bool],
    pub nsub: usize,
    pub dt_s: f64,
}

/// Run each world with `worlds[w]` set, tick after tick, until it is inactive, waits for a repair
/// (`Executor::apply_repair`), its fetcher's mode is a window mode, or it has run `max_ticks` ticks. Writes each run world's last tick's rows to
/// `last_rows (nworld * nsub * NFIELD)`, leaves the others' untouched, and returns the ticks each
/// world ran.
pub fn run_to_window(
    ex: &mut Executor,
    k: &mut KinematicWorlds<'_>,
    worlds: &[bool],
    max_ticks: u64,
    last_rows: &mut [f64],
) -> Result<Vec<u64>> {
    let (n, ns) = (ex.nworld(), k.nsub);
    if worlds.len() != n || k.anchor.len() != n * NFIELD || k.time_s.len() != n || last_rows.len() != n * ns * NFIELD || ns == 0 {
        return Err(Error::Shape(format!(
            "run_to_window: expected {n} world flags, anchors ({n}, {NFIELD}), clocks ({n},) and rows ({n}, nsub >= 1, {NFIELD}); \
             found {} flags, {} anchor values, {} clocks, {} row values with nsub {ns}",
            worlds.len(),
            k.anchor.len(),
            k.time_s.len(),
            last_rows.len()
        )));
    }
    let tau = 2.0 * std::f64::consts::PI;
    let (mut xy, mut yaw, mut prog) = ([vec![0.0; 2 * ns], vec![0.0; 2 * ns]], [vec![0.0; ns], vec![0.0; ns]], [vec![0.0; ns], vec![0.0; ns]]);
    let mut times = vec![0.0; ns];
    let mut ticks = vec![0u64; n];
    for w in (0..n).filter(|&w| worlds[w]) {
        let rows = &mut last_rows[w * ns * NFIELD..(w + 1) * ns * NFIELD];
        while ticks[w] < max_ticks {
            let c = ex.commands();
            let fetcher_mode = c.mode[w * NROBOT + 1];
            if !c.active[w] || ex.awaiting(w) || k.window.get(fetcher_mode as usize).copied().unwrap_or(false) {
                break;
            }
            let sync = c.sync_object[w];
            for r in 0..NROBOT {
                let (mode, route) = (c.mode[w * NROBOT + r], c.route[w * NROBOT + r] as i64);
                let moving = route >= 0 && k.moving_modes.contains(&mode);
                if moving && (route as usize >= k.table.nroute || k.table.count[w * k.table.nroute + route as usize] < 2) {
                    return Err(Error::Shape(format!("route: world {w} moves on route {route}, which it does not have")));
                }
                let st = &mut k.transport[r];
                let before = [st.xy[2 * w], st.xy[2 * w + 1]];
                advance_world(&k.table, &k.params[r], st, w, moving, route, ns, k.dt_s, &mut xy[r], &mut yaw[r], &mut prog[r]);
                let (dx, dy) = (st.xy[2 * w] - before[0], st.xy[2 * w + 1] - before[1]);
                let step = (dx * dx + dy * dy).sqrt();
                let ph = &mut k.gait.phase[r][w];
                *ph = (*ph + tau * step / k.gait.stride_m) % tau;
            }
            for (i, t) in times.iter_mut().enumerate() {
                *t = k.time_s[w] + k.dt_s * (i + 1) as f64;
            }
            rigid_rows_world(&k.anchor[w * NFIELD..(w + 1) * NFIELD], k.anchor_yaw[w], &times, &xy[0], &xy[1], &yaw[1],
                             &prog[0], &prog[1], sync, rows);
            ex.step_world_rows(w, rows, ns)?;
            k.time_s[w] = times[ns - 1];
            ticks[w] += 1;
        }
    }
    Ok(ticks)
}
