//! Dense Levenberg–Marquardt for small problems (a few to a few dozen unknowns).
//!
//! Minimises `F(x) = ½ Σ r_i(x)²` with Marquardt's scaled damping: each step solves
//! `(JᵀJ + λ diag(JᵀJ)) δ = −Jᵀr`, accepts it when the cost falls (λ ÷ 3), else rejects it
//! (λ × 4). Like Ceres' `Solver::Summary`, the outcome is a [`Report`]: why it stopped, the
//! initial and final cost, iterations, and whether the result is usable. A failed evaluation
//! (the model has no value at a trial point) counts as a rejected step, so an iteration that
//! fails returns the last good estimate.
//!
//! Degenerate cases: a rank-deficient `JᵀJ` is handled by the damping (λ grows until the system
//! is solvable); [`covariance`] reports `None` for a rank-deficient information matrix.

#![warn(missing_docs)]

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Stopping rules.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// At most this many accepted or failed iterations.
    pub max_iterations: usize,
    /// Stop when `max |Jᵀr|` falls below this (units of the cost per unit of x).
    pub gradient_tolerance: f64,
    /// Stop when `|δ| ≤ step_tolerance · (|x| + step_tolerance)`.
    pub step_tolerance: f64,
    /// Stop when the relative decrease of the cost falls below this.
    pub cost_tolerance: f64,
    /// The damping `λ` of the first step (relative to `diag(JᵀJ)`).
    pub initial_lambda: f64,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            max_iterations: 200,
            gradient_tolerance: 1e-30,
            step_tolerance: 1e-14,
            cost_tolerance: 1e-16,
            initial_lambda: 1e-4,
        }
    }
}

/// Why the solver stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The gradient vanished.
    GradientTolerance,
    /// The last accepted step was negligible.
    StepTolerance,
    /// The cost stopped decreasing.
    CostTolerance,
    /// Zero residuals: nothing left to minimise.
    ZeroCost,
    /// The iteration limit was reached; the estimate may not have converged.
    MaxIterations,
    /// No step could decrease the cost (λ grew beyond any use).
    NoDescent,
    /// The model could not be evaluated at the starting point.
    FailedAtStart,
}

/// What happened during a solve.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// Why it stopped.
    pub termination: Termination,
    /// `F(x0) = ½|r(x0)|²` (units of the residuals, squared).
    pub initial_cost: f64,
    /// `F` at the estimate.
    pub final_cost: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Number of residuals `m`.
    pub residual_count: usize,
    /// `√(2F/m)`, the RMS of the final residuals.
    pub final_rms: f64,
    /// Converged to a point that can be used.
    pub usable: bool,
}

/// The estimate, the report, and `JᵀJ` at the estimate (the information matrix for unit
/// residual variance).
#[derive(Clone, Debug)]
pub struct Solution {
    /// The estimate (the last accepted point).
    pub x: DVector<f64>,
    /// What happened.
    pub report: Report,
    /// `JᵀJ` at `x`.
    pub jtj: DMatrix<f64>,
    /// `r(x)`.
    pub residuals: DVector<f64>,
}

/// Minimises `½|r(x)|²` from `x0`. `model` returns the residuals and their Jacobian
/// (`m × n`), or `None` where the model has no value.
pub fn solve<F>(x0: DVector<f64>, mut model: F, options: &Options) -> Solution
where
    F: FnMut(&DVector<f64>) -> Option<(DVector<f64>, DMatrix<f64>)>,
{
    let n = x0.len();
    let Some((mut r, mut j)) = model(&x0) else {
        return Solution {
            report: Report {
                termination: Termination::FailedAtStart,
                initial_cost: f64::NAN,
                final_cost: f64::NAN,
                iterations: 0,
                residual_count: 0,
                final_rms: f64::NAN,
                usable: false,
            },
            jtj: DMatrix::zeros(n, n),
            residuals: DVector::zeros(0),
            x: x0,
        };
    };
    let cost_of = |r: &DVector<f64>| 0.5 * r.norm_squared();
    let mut x = x0;
    let initial_cost = cost_of(&r);
    let mut cost = initial_cost;
    let mut lambda = options.initial_lambda;
    let mut iterations = 0;
    let termination = loop {
        if cost == 0.0 {
            break Termination::ZeroCost;
        }
        let jtj = j.transpose() * &j;
        let gradient = j.transpose() * &r;
        if gradient.amax() <= options.gradient_tolerance {
            break Termination::GradientTolerance;
        }
        if iterations >= options.max_iterations {
            break Termination::MaxIterations;
        }
        iterations += 1;
        let mut accepted = None;
        while lambda < 1e16 {
            let mut damped = jtj.clone();
            for i in 0..n {
                let d = jtj[(i, i)].max(1e-300);
                damped[(i, i)] += lambda * d;
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&(-&gradient))) else {
                lambda *= 4.0;
                continue;
            };
            let trial = &x + &step;
            match model(&trial) {
                Some((r_trial, j_trial)) if cost_of(&r_trial) < cost => {
                    accepted = Some((trial, r_trial, j_trial, step));
                    lambda = (lambda / 3.0).max(1e-12);
                    break;
                }
                _ => lambda *= 4.0,
            }
        }
        let Some((trial, r_trial, j_trial, step)) = accepted else {
            break Termination::NoDescent;
        };
        let new_cost = cost_of(&r_trial);
        let decrease = (cost - new_cost) / cost;
        x = trial;
        r = r_trial;
        j = j_trial;
        cost = new_cost;
        if step.norm() <= options.step_tolerance * (x.norm() + options.step_tolerance) {
            break Termination::StepTolerance;
        }
        if decrease <= options.cost_tolerance {
            break Termination::CostTolerance;
        }
    };
    let usable = cost.is_finite()
        && !matches!(
            termination,
            Termination::FailedAtStart | Termination::MaxIterations
        );
    let m = r.len();
    Solution {
        report: Report {
            termination,
            initial_cost,
            final_cost: cost,
            iterations,
            residual_count: m,
            final_rms: if m > 0 {
                (2.0 * cost / m as f64).sqrt()
            } else {
                0.0
            },
            usable,
        },
        jtj: j.transpose() * &j,
        residuals: r,
        x,
    }
}

/// Central-difference Jacobian of `f` at `x` with per-unknown steps `h`.
pub fn numeric_jacobian<F>(mut f: F, x: &DVector<f64>, h: &[f64]) -> Option<DMatrix<f64>>
where
    F: FnMut(&DVector<f64>) -> Option<DVector<f64>>,
{
    let mut columns = Vec::with_capacity(x.len());
    for i in 0..x.len() {
        let mut plus = x.clone();
        plus[i] += h[i];
        let mut minus = x.clone();
        minus[i] -= h[i];
        let column = (f(&plus)? - f(&minus)?) / (2.0 * h[i]);
        columns.push(column);
    }
    Some(DMatrix::from_columns(&columns))
}

/// `(JᵀJ)⁻¹` scaled by `sigma2`, or `None` when the information matrix is rank deficient
/// (smallest singular value below `1e-12` of the largest).
pub fn covariance(jtj: &DMatrix<f64>, sigma2: f64) -> Option<DMatrix<f64>> {
    let svd = jtj.clone().svd(true, true);
    let max = svd.singular_values.max();
    if !(max > 0.0) || svd.singular_values.min() < 1e-12 * max {
        return None;
    }
    svd.pseudo_inverse(0.0).ok().map(|inv| inv * sigma2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_an_exponential_exactly() {
        // y = 2 exp(−0.5 t), noise free: the solver must land on (2, −0.5).
        let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.25).collect();
        let y: Vec<f64> = t.iter().map(|t| 2.0 * (-0.5 * t).exp()).collect();
        let model = |x: &DVector<f64>| {
            let r = DVector::from_iterator(
                t.len(),
                t.iter().zip(&y).map(|(t, y)| x[0] * (x[1] * t).exp() - y),
            );
            let j = DMatrix::from_fn(t.len(), 2, |i, k| {
                if k == 0 {
                    (x[1] * t[i]).exp()
                } else {
                    x[0] * t[i] * (x[1] * t[i]).exp()
                }
            });
            Some((r, j))
        };
        let solution = solve(
            DVector::from_vec(vec![1.0, 0.0]),
            model,
            &Options::default(),
        );
        assert!(solution.report.usable, "{:?}", solution.report);
        assert!((solution.x[0] - 2.0).abs() < 1e-10, "{}", solution.x);
        assert!((solution.x[1] + 0.5).abs() < 1e-10, "{}", solution.x);
        assert!(solution.report.final_cost < 1e-20);
    }

    #[test]
    fn failed_start_is_reported_not_panicked() {
        let solution = solve(DVector::from_vec(vec![1.0]), |_| None, &Options::default());
        assert_eq!(solution.report.termination, Termination::FailedAtStart);
        assert!(!solution.report.usable);
    }

    #[test]
    fn numeric_jacobian_matches_analytic() {
        let f = |x: &DVector<f64>| Some(DVector::from_vec(vec![x[0] * x[1], x[1].sin()]));
        let x = DVector::from_vec(vec![0.7, 1.3]);
        let j = numeric_jacobian(f, &x, &[1e-6, 1e-6]).unwrap();
        let expected = DMatrix::from_row_slice(2, 2, &[1.3, 0.7, 0.0, 1.3f64.cos()]);
        assert!((j - expected).amax() < 1e-9);
    }

    #[test]
    fn covariance_refuses_rank_deficiency() {
        let jtj = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert!(covariance(&jtj, 1.0).is_none());
        let jtj = DMatrix::from_row_slice(2, 2, &[4.0, 0.0, 0.0, 1.0]);
        let cov = covariance(&jtj, 1.0).unwrap();
        assert!((cov[(0, 0)] - 0.25).abs() < 1e-15 && (cov[(1, 1)] - 1.0).abs() < 1e-15);
    }
}
