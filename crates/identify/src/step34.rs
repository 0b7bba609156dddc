//! Steps 3 and 4: `L`, then `S` and `D` (paper sections 3.3 and 3.4).
//!
//! Step 3. With `A_{j,k} = A_j⁰ + q_{j,k} x_B` from step 1 and the measured leg direction
//! `u_{j,k}`, `B_{j,k} = A_{j,k} + L u_{j,k}` (eq. 6). `|B1B2|` and `|B3B4|` are the same at every
//! pose (eq. 7), so `L` minimises
//!
//! ```text
//! F2(L) = Σ_k (|B1B2|²_{k+1} − |B1B2|²_k)² + (|B3B4|²_{k+1} − |B3B4|²_k)²
//! ```
//!
//! over consecutive poses. Each `|B_iB_j|²_k = c0 + c1 L + c2 L²` is quadratic in `L`, so `F2` is
//! a quartic: its minimum is found exactly among the real roots of the cubic `F2′`, with no
//! starting value (the paper minimises it numerically). Step 3 does not use step 2.
//!
//! Step 4. `S = |B1B2|/2` (mean over poses and both pairs); `D` from the corrected eq. (8),
//! `B1B3·y_B = 2D = 2H + L (u3 − u1)·y_B`, i.e. `D = H + (L/2)(u3 − u1)·y_B`, averaged over poses and
//! over both leg pairs (1, 3) and (2, 4) (the paper uses one "for instance").
//!
//! The leg direction `u_j` of a photo is the normalised mean of its two bars' directions (the
//! bars are parallel); a leg with neither bar seen leaves that photo out of the terms it enters.
//!
//! Degenerate: fewer than two poses with both legs of a pair seen; `F2` flat (all poses with the
//! same leg directions); no positive stationary point.

use legcal_dataset::Photo;
use legcal_model::Side;
use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::step1::Step1;
use crate::IdentifyError;

/// Mean direction of leg `leg`'s bars in a photo (camera frame), if any bar was seen.
pub fn leg_direction(photo: &Photo, leg: usize) -> Option<Vector3<f64>> {
    let sum: Vector3<f64> = Side::BOTH
        .iter()
        .filter_map(|&side| photo.bar(leg, side))
        .map(|bar| bar.axis_in_cam.dir)
        .sum();
    (sum.norm() > 0.0).then(|| sum.normalize())
}

/// `|B_first B_second|² = c0 + c1 L + c2 L²` of one pose, as `[c0, c1, c2]`.
fn distance_quadratic(
    step1: &Step1,
    photo: &Photo,
    first: usize,
    second: usize,
) -> Option<[f64; 3]> {
    let u_first = leg_direction(photo, first)?;
    let u_second = leg_direction(photo, second)?;
    let da =
        step1.joint_in_cam(second, photo.q[second]) - step1.joint_in_cam(first, photo.q[first]);
    let du = u_second - u_first;
    Some([da.norm_squared(), 2.0 * da.dot(&du), du.norm_squared()])
}

/// What step 3 found.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Step3Report {
    /// Consecutive-pose differences used, per pair (1–2, 3–4).
    pub differences: [usize; 2],
    /// `F2` at the minimum (m⁴).
    pub f2_m4: f64,
    /// `F2″` at the minimum (m²): the curvature that pins `L` down.
    pub curvature_m2: f64,
    /// Standard deviation over poses of `|B1B2|` and `|B3B4|` at the identified `L` (m).
    pub spread_m: [f64; 2],
}

/// Runs step 3; returns `L`.
pub fn step3(photos: &[Photo], step1: &Step1) -> Result<(f64, Step3Report), IdentifyError> {
    // F2(L) = Σ (Δc0 + Δc1 L + Δc2 L²)²: accumulate the quartic's coefficients.
    let mut quartic = [0.0f64; 5];
    let mut differences = [0usize; 2];
    for (pair, (first, second)) in [(0usize, 1usize), (2, 3)].into_iter().enumerate() {
        let quadratics: Vec<[f64; 3]> = photos
            .iter()
            .filter_map(|p| distance_quadratic(step1, p, first, second))
            .collect();
        for w in quadratics.windows(2) {
            let d = [w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]];
            for i in 0..3 {
                for k in 0..3 {
                    quartic[i + k] += d[i] * d[k];
                }
            }
            differences[pair] += 1;
        }
    }
    if differences[0] + differences[1] == 0 {
        return Err(IdentifyError::TooFewPosesForLength {
            pair_a: differences[0],
            pair_b: differences[1],
        });
    }
    let f2 = |l: f64| quartic.iter().rev().fold(0.0, |acc, c| acc * l + c);
    let df2 = |l: f64| {
        quartic[1] + 2.0 * quartic[2] * l + 3.0 * quartic[3] * l * l + 4.0 * quartic[4] * l.powi(3)
    };
    let d2f2 = |l: f64| 2.0 * quartic[2] + 6.0 * quartic[3] * l + 12.0 * quartic[4] * l * l;
    if !(quartic[4] > 0.0) {
        return Err(IdentifyError::DegenerateLength {
            reason: "the leg directions do not change between poses; F2 does not depend on L"
                .to_string(),
        });
    }
    // Roots of F2′ = 4a L³ + 3b L² + 2c L + d: eigenvalues of the companion matrix, polished by
    // Newton steps.
    let (a, b, c, d) = (
        4.0 * quartic[4],
        3.0 * quartic[3],
        2.0 * quartic[2],
        quartic[1],
    );
    let companion = Matrix3::new(-b / a, -c / a, -d / a, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
    let mut best: Option<f64> = None;
    for root in companion.complex_eigenvalues().iter() {
        if root.im.abs() > 1e-6 * root.re.abs().max(1.0) {
            continue;
        }
        let mut l = root.re;
        for _ in 0..5 {
            let curvature = d2f2(l);
            if curvature != 0.0 {
                l -= df2(l) / curvature;
            }
        }
        if l > 0.0 && d2f2(l) > 0.0 && best.is_none_or(|b| f2(l) < f2(b)) {
            best = Some(l);
        }
    }
    let l = best.ok_or_else(|| IdentifyError::DegenerateLength {
        reason: "F2 has no minimum at a positive length".to_string(),
    })?;

    let mut spread_m = [0.0; 2];
    for (pair, (first, second)) in [(0usize, 1usize), (2, 3)].into_iter().enumerate() {
        let lengths: Vec<f64> = photos
            .iter()
            .filter_map(|p| distance_quadratic(step1, p, first, second))
            .map(|q| (q[0] + q[1] * l + q[2] * l * l).max(0.0).sqrt())
            .collect();
        spread_m[pair] = std_dev(&lengths);
    }
    Ok((
        l,
        Step3Report {
            differences,
            f2_m4: f2(l),
            curvature_m2: d2f2(l),
            spread_m,
        },
    ))
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

fn std_dev(values: &[f64]) -> f64 {
    if values.len() < 2 {
        return 0.0;
    }
    let m = mean(values);
    (values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (values.len() - 1) as f64).sqrt()
}

/// What step 4 found.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Step4Report {
    /// Values of `|B1B2|/2`, `|B3B4|/2` used.
    pub s_count: usize,
    /// Their standard deviation (m).
    pub s_spread_m: f64,
    /// Values of `H + (L/2)(u3 − u1)·y_B` and `H + (L/2)(u4 − u2)·y_B` used.
    pub d_count: usize,
    /// Their standard deviation (m).
    pub d_spread_m: f64,
}

/// Runs step 4 with `H` from step 2 and `L` from step 3; returns `(S, D)`.
pub fn step4(
    photos: &[Photo],
    step1: &Step1,
    h: f64,
    l: f64,
) -> Result<(f64, f64, Step4Report), IdentifyError> {
    let mut half_spans = Vec::new();
    let mut d_values = Vec::new();
    let joint_b = |photo: &Photo, leg: usize| -> Option<Point3<f64>> {
        Some(step1.joint_in_cam(leg, photo.q[leg]) + l * leg_direction(photo, leg)?)
    };
    for photo in photos {
        for (first, second) in [(0, 1), (2, 3)] {
            if let (Some(b1), Some(b2)) = (joint_b(photo, first), joint_b(photo, second)) {
                half_spans.push((b2 - b1).norm() / 2.0);
            }
        }
        for (first, second) in [(0, 2), (1, 3)] {
            if let (Some(u1), Some(u3)) =
                (leg_direction(photo, first), leg_direction(photo, second))
            {
                d_values.push(h + l / 2.0 * (u3 - u1).dot(&step1.y_b_in_cam));
            }
        }
    }
    if half_spans.is_empty() || d_values.is_empty() {
        return Err(IdentifyError::TooFewPosesForPlate {
            s_values: half_spans.len(),
            d_values: d_values.len(),
        });
    }
    Ok((
        mean(&half_spans),
        mean(&d_values),
        Step4Report {
            s_count: half_spans.len(),
            s_spread_m: std_dev(&half_spans),
            d_count: d_values.len(),
            d_spread_m: std_dev(&d_values),
        },
    ))
}
