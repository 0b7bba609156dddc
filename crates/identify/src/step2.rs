//! Step 2: `(q02, q03, q04, H)` from the invariance of scalar products (paper section 3.2).
//!
//! `V = (A1⁰A2⁰, A1⁰A3⁰, A1⁰A4⁰)` (eq. 4) is known in the camera frame from step 1 and, in the
//! base frame, `A1⁰A2⁰ = q02 x_B`, `A1⁰A3⁰ = q03 x_B + 2H y_B`, `A1⁰A4⁰ = q04 x_B + 2H y_B`.
//! Scalar products do not depend on the frame, so (eq. 5)
//!
//! ```text
//! F1(q02, q03, q04, H) = Σ_{p ≥ q} (V_p·V_q|cam − V_p·V_q|base)²
//! ```
//!
//! Departure from the paper: its sum is written over `p > q` (three terms, too few for four
//! unknowns) while the text counts six independent equations; the six products `p ≥ q` are
//! used here. Closed-form start from `G = VᵀV`: `q02 = √G11`, `q03 = G12/q02`, `q04 = G13/q02`,
//! `H = √(G22 − q03²)/2`; then Levenberg–Marquardt.
//!
//! Degenerate: `G11 = 0` (A1⁰ = A2⁰) or `G22 ≤ q03²` (rail 2 on rail 1's line).

use legcal_lsq::{solve, Options, Report};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::IdentifyError;

/// What step 2 found and how well.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Step2Report {
    /// Closed-form start `(q02, q03, q04, H)`, m.
    pub start: [f64; 4],
    /// The least-squares refinement from that start.
    pub solver: Report,
    /// Final `V_p·V_q|cam − V_p·V_q|base` for (p, q) = 11, 12, 13, 22, 23, 33 (m²).
    pub residuals_m2: [f64; 6],
}

/// `(q02, q03, q04, H)`.
#[derive(Clone, Debug)]
pub struct Step2 {
    /// Encoder offset of actuator 2 (m).
    pub q02: f64,
    /// Encoder offset of actuator 3 (m).
    pub q03: f64,
    /// Encoder offset of actuator 4 (m).
    pub q04: f64,
    /// Half the distance between the rails (m).
    pub h: f64,
    /// How well.
    pub report: Step2Report,
}

const PAIRS: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

/// Base-frame vectors `V` for parameters `x = (q02, q03, q04, H)`, and their derivatives.
fn base_vectors(x: &DVector<f64>) -> ([Vector3<f64>; 3], [[Vector3<f64>; 4]; 3]) {
    let (q02, q03, q04, h) = (x[0], x[1], x[2], x[3]);
    let v = [
        Vector3::new(q02, 0.0, 0.0),
        Vector3::new(q03, 2.0 * h, 0.0),
        Vector3::new(q04, 2.0 * h, 0.0),
    ];
    let e = |i: usize, value: f64| {
        let mut d = Vector3::zeros();
        d[i] = value;
        d
    };
    let zero = Vector3::zeros();
    let dv = [
        [e(0, 1.0), zero, zero, zero],
        [zero, e(0, 1.0), zero, e(1, 2.0)],
        [zero, zero, e(0, 1.0), e(1, 2.0)],
    ];
    (v, dv)
}

/// Runs step 2 on the joint centres `A_j⁰` (camera frame).
pub fn step2(a0_in_cam: &[nalgebra::Point3<f64>; 4]) -> Result<Step2, IdentifyError> {
    let v_cam = [
        a0_in_cam[1] - a0_in_cam[0],
        a0_in_cam[2] - a0_in_cam[0],
        a0_in_cam[3] - a0_in_cam[0],
    ];
    let g = Matrix3::from_fn(|p, q| v_cam[p].dot(&v_cam[q]));
    if !(g[(0, 0)] > 0.0) {
        return Err(IdentifyError::DegenerateStep2 {
            reason: "A1⁰ and A2⁰ coincide".to_string(),
        });
    }
    let q02 = g[(0, 0)].sqrt();
    let q03 = g[(0, 1)] / q02;
    let q04 = g[(0, 2)] / q02;
    let h2 = g[(1, 1)] - q03 * q03;
    if !(h2 > 0.0) {
        return Err(IdentifyError::DegenerateStep2 {
            reason: "A3⁰ lies on the line of rail 1".to_string(),
        });
    }
    let start = [q02, q03, q04, h2.sqrt() / 2.0];

    let model = |x: &DVector<f64>| {
        let (v, dv) = base_vectors(x);
        let mut r = DVector::zeros(6);
        let mut j = DMatrix::zeros(6, 4);
        for (row, &(p, q)) in PAIRS.iter().enumerate() {
            r[row] = g[(p, q)] - v[p].dot(&v[q]);
            for k in 0..4 {
                j[(row, k)] = -(dv[p][k].dot(&v[q]) + v[p].dot(&dv[q][k]));
            }
        }
        Some((r, j))
    };
    let solution = solve(DVector::from_row_slice(&start), model, &Options::default());
    let x = &solution.x;
    let mut residuals_m2 = [0.0; 6];
    residuals_m2.copy_from_slice(solution.residuals.as_slice());
    Ok(Step2 {
        q02: x[0],
        q03: x[1],
        q04: x[2],
        h: x[3],
        report: Step2Report {
            start,
            solver: solution.report,
            residuals_m2,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Rotation3};

    #[test]
    fn recovers_the_parameters_from_rotated_joint_centres() {
        let (q02, q03, q04, h) = (1.5675, 1.2190, 2.7867, 0.4985);
        let cam_from_base = Rotation3::from_euler_angles(0.3, -1.1, 2.0);
        let t = Vector3::new(0.2, -0.1, 1.3);
        let a0 = [
            Point3::from(t),
            Point3::from(t + cam_from_base * Vector3::new(q02, 0.0, 0.0)),
            Point3::from(t + cam_from_base * Vector3::new(q03, 2.0 * h, 0.0)),
            Point3::from(t + cam_from_base * Vector3::new(q04, 2.0 * h, 0.0)),
        ];
        let s = step2(&a0).unwrap();
        for (found, truth) in [(s.q02, q02), (s.q03, q03), (s.q04, q04), (s.h, h)] {
            assert!((found - truth).abs() < 1e-12, "{found} vs {truth}");
        }
        assert!(s.report.solver.usable);
    }

    #[test]
    fn coincident_centres_are_an_error() {
        let p = Point3::new(0.0, 0.0, 1.0);
        assert!(step2(&[p, p, p, p]).is_err());
    }
}
