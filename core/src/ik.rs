//! Batched damped-least-squares IK step (nalgebra), used by the APPROACH controller.
//!
//! For every world, `dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e` with `J` the task Jacobian `(m, nv)` (m = 6 for
//! position + orientation, 3 for position only) and `e` the task-space error `(m,)`. Solving the
//! `m × m` system (Cholesky, SPD for λ > 0) instead of the `nv × nv` one keeps it cheap for
//! many joints. Arrays are flat row-major: `jac (nworld, m, nv)`, `err (nworld, m)`, `dq (nworld, nv)`.
use nalgebra::{SMatrix, SVector};

use crate::error::{Error, Result};

/// Solve one batch; returns `dq` as a flat `(nworld, nv)` vector.
pub fn dls_step(jac: &[f64], err: &[f64], nworld: usize, m: usize, nv: usize, damping: f64) -> Result<Vec<f64>> {
    let mut dq = vec![0.0; nworld * nv];
    dls_step_into(jac, err, nworld, m, nv, damping, &mut dq)?;
    Ok(dq)
}

/// As [`dls_step`], writing into `dq` (length `nworld * nv`).
pub fn dls_step_into(
    jac: &[f64],
    err: &[f64],
    nworld: usize,
    m: usize,
    nv: usize,
    damping: f64,
    dq: &mut [f64],
) -> Result<()> {
    if m != 3 && m != 6 {
        return Err(Error::Shape(format!("ik jac: expected task rows m = 3 or 6, found m = {m}")));
    }
    if nv == 0 || jac.len() != nworld * m * nv || err.len() != nworld * m || dq.len() != nworld * nv {
        return Err(Error::Shape(format!(
            "ik: expected jac ({nworld}, {m}, nv >= 1) = {} values, err ({nworld}, {m}) = {} values, dq ({nworld}, {nv}); found jac {} values, err {} values, dq {} values",
            nworld * m * nv,
            nworld * m,
            jac.len(),
            err.len(),
            dq.len()
        )));
    }
    if !(damping.is_finite() && damping >= 0.0) {
        return Err(Error::Config(format!("ik damping: expected a finite value >= 0, found {damping}")));
    }
    for w in 0..nworld {
        let j = &jac[w * m * nv..(w + 1) * m * nv];
        let e = &err[w * m..(w + 1) * m];
        let out = &mut dq[w * nv..(w + 1) * nv];
        let ok = match m {
            3 => solve_world::<3>(j, e, nv, damping, out),
            _ => solve_world::<6>(j, e, nv, damping, out),
        };
        if !ok {
            return Err(Error::Config(format!(
                "ik world {w}: expected J Jᵀ + λ² I to be positive definite, found it singular (damping {damping}); use damping > 0"
            )));
        }
    }
    Ok(())
}

/// One world with a fixed task dimension `M` (stack matrices, no allocation).
fn solve_world<const M: usize>(j: &[f64], e: &[f64], nv: usize, damping: f64, out: &mut [f64]) -> bool {
    let mut a = SMatrix::<f64, M, M>::zeros();
    for r in 0..M {
        for c in r..M {
            let s: f64 = (0..nv).map(|k| j[r * nv + k] * j[c * nv + k]).sum();
            a[(r, c)] = s;
            a[(c, r)] = s;
        }
        a[(r, r)] += damping * damping;
    }
    let Some(chol) = a.cholesky() else { return false };
    let y = chol.solve(&SVector::<f64, M>::from_column_slice(e));
    for (k, o) in out.iter_mut().enumerate() {
        *o = (0..M).map(|r| j[r * nv + k] * y[r]).sum();
    }
    out.iter().all(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_position_case() {
        // J = diag(1, 2, 1), λ = 1, e = (1, 1, 1):
        // J Jᵀ + I = diag(2, 5, 2) → y = (1/2, 1/5, 1/2) → dq = Jᵀ y = (0.5, 0.4, 0.5).
        let jac = [1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0];
        let dq = dls_step(&jac, &[1.0, 1.0, 1.0], 1, 3, 3, 1.0).expect("solve");
        for (a, b) in dq.iter().zip([0.5, 0.4, 0.5]) {
            assert!((a - b).abs() < 1e-12, "{dq:?}");
        }
    }

    #[test]
    fn redundant_arm_matches_closed_form() {
        // one-row-per-axis task with 2 joints on x: J row x = [1, 1]; others decoupled joints.
        // world 0: m = 3, nv = 4: J = [[1,1,0,0],[0,0,1,0],[0,0,0,1]], λ = 0.5, e = (1, 0, 0)
        // J Jᵀ + λ² I = diag(2.25, 1.25, 1.25) → y = (1/2.25, 0, 0) → dq = (0.4444, 0.4444, 0, 0)
        let j0 = [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        // world 1: undamped pseudo-inverse of identity-like J reproduces e
        let j1 = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let jac: Vec<f64> = j0.iter().chain(j1.iter()).copied().collect();
        let err = [1.0, 0.0, 0.0, 0.3, -0.2, 0.1];
        let dq = dls_step(&jac, &err, 2, 3, 4, 0.5).expect("solve");
        let expect0 = [1.0 / 2.25, 1.0 / 2.25, 0.0, 0.0];
        let expect1 = [0.3 / 1.25, -0.2 / 1.25, 0.1 / 1.25, 0.0];
        for (a, b) in dq.iter().zip(expect0.iter().chain(expect1.iter())) {
            assert!((a - b).abs() < 1e-12, "{dq:?}");
        }
    }

    #[test]
    fn six_row_task_satisfies_the_normal_equations() {
        // (JᵀJ + λ²I) dq = Jᵀ e is the equivalent primal form; check it for a dense 6x7 J.
        let nv = 7;
        let jac: Vec<f64> = (0..6 * nv).map(|i| ((i * 37 % 11) as f64 - 5.0) / 7.0).collect();
        let err: Vec<f64> = (0..6).map(|i| (i as f64 - 2.5) / 10.0).collect();
        let lam = 0.1;
        let dq = dls_step(&jac, &err, 1, 6, nv, lam).expect("solve");
        for c in 0..nv {
            let lhs: f64 = (0..nv)
                .map(|k| (0..6).map(|r| jac[r * nv + c] * jac[r * nv + k]).sum::<f64>() * dq[k])
                .sum::<f64>()
                + lam * lam * dq[c];
            let rhs: f64 = (0..6).map(|r| jac[r * nv + c] * err[r]).sum();
            assert!((lhs - rhs).abs() < 1e-10, "col {c}: {lhs} vs {rhs}");
        }
    }

    #[test]
    fn shape_and_singular_errors() {
        assert!(matches!(dls_step(&[0.0; 8], &[0.0; 4], 1, 4, 2, 0.1), Err(Error::Shape(_))));
        assert!(matches!(dls_step(&[0.0; 5], &[0.0; 3], 1, 3, 2, 0.1), Err(Error::Shape(_))));
        // zero Jacobian with zero damping is singular
        assert!(matches!(dls_step(&[0.0; 6], &[1.0; 3], 1, 3, 2, 0.0), Err(Error::Config(_))));
        // with damping it is fine and gives zero motion
        assert_eq!(dls_step(&[0.0; 6], &[1.0; 3], 1, 3, 2, 0.1).expect("ok"), vec![0.0, 0.0]);
    }
}
