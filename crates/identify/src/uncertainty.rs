//! First-order propagation of the bar axes' covariances to the four-step parameters.
//!
//! The four steps are a deterministic map `θ = f(o_1, …, o_n)` from the bar observations
//! `o_b = (u_b, point_b)` (6 numbers each) to the parameters. With independent observations of
//! covariance `Σ_b`, `Cov θ ≈ Σ_b J_b Σ_b J_bᵀ`, `J_b = ∂f/∂o_b` by central differences through
//! the whole pipeline (the pipeline re-normalises `u`, so the part of `Σ_b` along `u` has no
//! effect, as it should not).

use legcal_dataset::Photo;
use legcal_model::{Line3, Params};
use nalgebra::{Matrix6, SMatrix};

use crate::{four_step_planned, Plan};

/// Central-difference step on each component of `u` (unitless) and `point` (m).
const DIFFERENCE_STEP: f64 = 1e-7;

/// The 7×7 covariance of `(H, q02, q03, q04, S, D, L)`, or `None` when some bar carries no
/// covariance or the pipeline fails at a perturbed point.
pub fn propagate(photos: &[Photo], plan: &Plan) -> Option<SMatrix<f64, 7, 7>> {
    let mut covariance = SMatrix::<f64, 7, 7>::zeros();
    let mut perturbed = photos.to_vec();
    for (p, photo) in photos.iter().enumerate() {
        for (b, bar) in photo.bars.iter().enumerate() {
            let cov: Matrix6<f64> = bar.cov?;
            let mut jacobian = SMatrix::<f64, 7, 6>::zeros();
            for component in 0..6 {
                let mut evaluate = |sign: f64| -> Option<[f64; 7]> {
                    let mut u = bar.axis_in_cam.dir;
                    let mut point = bar.axis_in_cam.point;
                    if component < 3 {
                        u[component] += sign * DIFFERENCE_STEP;
                    } else {
                        point[component - 3] += sign * DIFFERENCE_STEP;
                    }
                    perturbed[p].bars[b].axis_in_cam = Line3::new(point, u)?;
                    let result = four_step_planned(&perturbed, plan).ok();
                    perturbed[p].bars[b].axis_in_cam = bar.axis_in_cam;
                    result.map(|r| r.params.to_array())
                };
                let plus = evaluate(1.0)?;
                let minus = evaluate(-1.0)?;
                for i in 0..7 {
                    jacobian[(i, component)] = (plus[i] - minus[i]) / (2.0 * DIFFERENCE_STEP);
                }
            }
            covariance += jacobian * cov * jacobian.transpose();
        }
    }
    Some(covariance)
}

/// Standard deviations from a covariance, as parameters.
pub fn std_devs(covariance: &SMatrix<f64, 7, 7>) -> Params {
    Params::from_array(std::array::from_fn(|i| covariance[(i, i)].max(0.0).sqrt()))
}
