//! Step 1: the joint centres and the base frame in the camera frame (paper section 3.1).
//!
//! With actuator j locked, every axis of the bar on side `+1` passes through the fixed sphere
//! centre `P_j`: `(P − M_k) × u_k = 0` for all k (paper eq. 2). Stacking the `3N` equations
//! `[u_k]× P = [u_k]× M_k` and solving them in the least-squares sense gives the point nearest
//! to all lines; likewise `P'` from side `−1`, and `A_{j,m} = (P + P')/2` (eq. 3). Departure:
//! the paper solves by SVD; here QR (see [`nearest_point_to_lines`]).
//!
//! The rails give `x_B`: `A1, A2` lie on one line and `A3, A4` on a parallel one, so `x_B` is the
//! principal direction of the joint centres with each rail's mean removed. `y_B` is the rail-1 to
//! rail-2 offset with its `x_B` part removed, `z_B = x_B × y_B`; the sign of `x_B` is the one that
//! puts the plate at `z < 0` (the observed `u` point from base to plate, `u·z_B < 0`) with rail 2
//! at `+y`. Then `A_j⁰ = A_{j,m} − q_{j,m} x_B`, averaged over the groups of actuator j.
//!
//! Degenerate: fewer than two distinct bar directions in a group (the lines meet nowhere in
//! particular: reported through the condition number), all joint centres on one line (no
//! `y_B`).

use legcal_dataset::Photo;
use legcal_model::{LegGeometry, Line3, Side};
use nalgebra::{DMatrix, DVector, Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::plan::LockGroup;
use crate::IdentifyError;

/// Largest condition number of a step-1 system still solved (ratio of the extreme singular
/// values of the stacked cross-product system; 1 is ideal).
pub const MAX_STEP1_CONDITION: f64 = 1e8;

/// The fit of one sphere centre to the axes through it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CentreFit {
    /// The bar's side (±1 in the file).
    pub side: Side,
    /// Axes fitted (one per photo of the group that sees the bar).
    pub lines: usize,
    /// RMS distance from the fitted centre to the axes (m).
    pub rms_distance_m: f64,
    /// Largest distance from the fitted centre to an axis (m).
    pub worst_distance_m: f64,
    /// Largest over smallest non-trivial singular value of the stacked system.
    pub condition: f64,
}

/// One locked group's result.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GroupReport {
    /// The locked actuator (and leg), 1-based.
    pub actuator: usize,
    /// Its encoder reading (m).
    pub q_locked: f64,
    /// The group's photos.
    pub images: Vec<String>,
    /// The fit of each bar's sphere centre.
    pub sides: Vec<CentreFit>,
    /// `A_{j,m}` in the camera frame (m).
    pub joint_centre_in_cam: [f64; 3],
}

/// What step 1 found and how well.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Step1Report {
    /// Every locked group's fit.
    pub groups: Vec<GroupReport>,
    /// RMS distance of the joint centres from the two fitted parallel rail lines (m).
    pub rail_rms_m: f64,
}

/// The base frame and the joint centres at zero encoder reading, in the camera frame.
#[derive(Clone, Debug)]
pub struct Step1 {
    /// `x_B` (along the rails), unit vector in the camera frame.
    pub x_b_in_cam: Vector3<f64>,
    /// `y_B`, unit vector in the camera frame.
    pub y_b_in_cam: Vector3<f64>,
    /// `z_B` (normal to the rail plane, away from the plate), unit vector in the camera frame.
    pub z_b_in_cam: Vector3<f64>,
    /// `A_j⁰`, legs 1..4 (m, camera frame).
    pub a0_in_cam: [Point3<f64>; 4],
    /// How well.
    pub report: Step1Report,
}

impl Step1 {
    /// `A_j` in the camera frame for encoder reading `q_j`.
    pub fn joint_in_cam(&self, leg: usize, q: f64) -> Point3<f64> {
        self.a0_in_cam[leg] + q * self.x_b_in_cam
    }
}

/// Least-squares point nearest to a set of lines from the stacked `[u]× P = [u]× M` (paper
/// eq. 2). Returns the point, the RMS and worst distance to the lines, and the condition number.
pub fn nearest_point_to_lines(lines: &[Line3]) -> Option<(Point3<f64>, f64, f64, f64)> {
    let mut a = DMatrix::zeros(3 * lines.len(), 3);
    let mut b = DVector::zeros(3 * lines.len());
    for (k, line) in lines.iter().enumerate() {
        let cross = line.dir.cross_matrix();
        a.view_mut((3 * k, 0), (3, 3)).copy_from(&cross);
        b.rows_mut(3 * k, 3).copy_from(&(cross * line.point.coords));
    }
    // Solved through QR: nalgebra's SVD of this tall system loses about 1e-8 m (measured on
    // exact lines), its QR keeps 1e-15. The singular values (those of R) give the conditioning.
    let qr = a.qr();
    let r = qr.r();
    let singular_values = r.clone().singular_values();
    let max = singular_values.max();
    let min = singular_values.min();
    let condition = if min > 0.0 { max / min } else { f64::INFINITY };
    if !condition.is_finite() || condition > MAX_STEP1_CONDITION {
        return None;
    }
    let solution = r.solve_upper_triangular(&(qr.q().transpose() * b))?;
    let p = Point3::new(solution[0], solution[1], solution[2]);
    let distances: Vec<f64> = lines.iter().map(|l| l.distance_to(&p)).collect();
    let rms = (distances.iter().map(|d| d * d).sum::<f64>() / distances.len() as f64).sqrt();
    let worst = distances.iter().fold(0.0f64, |m, &d| m.max(d));
    Some((p, rms, worst, condition))
}

/// A locked group's joint centre `A_{j,m}`: the mean of its two bars' sphere centres, or, with
/// one bar seen, that bar's sphere centre `P_s` waiting for the base frame
/// (`A = P_s − s·w_j·e_j`, `e_j` turned into the camera frame).
enum GroupCentre {
    Both(Point3<f64>),
    One(Side, Point3<f64>),
}

/// The base axes in the camera frame and the rails' RMS from joint centres `(leg, q, A)`.
fn base_axes(
    photos: &[Photo],
    centres: &[(usize, f64, Point3<f64>)],
) -> Result<([Vector3<f64>; 3], f64), IdentifyError> {
    // Two parallel rails: pool the joint centres of each rail about the rail's mean.
    let rail_of = |leg: usize| usize::from(leg >= 2);
    let mut rail_mean = [Vector3::zeros(); 2];
    let mut rail_count = [0usize; 2];
    for &(leg, _, c) in centres {
        rail_mean[rail_of(leg)] += c.coords;
        rail_count[rail_of(leg)] += 1;
    }
    for r in 0..2 {
        rail_mean[r] /= rail_count[r].max(1) as f64;
    }
    let mut scatter = Matrix3::zeros();
    for &(leg, _, c) in centres {
        let d = c.coords - rail_mean[rail_of(leg)];
        scatter += d * d.transpose();
    }
    let eigen = scatter.symmetric_eigen();
    let (largest, _) = eigen
        .eigenvalues
        .iter()
        .enumerate()
        .fold(
            (0, f64::MIN),
            |best, (i, &v)| if v > best.1 { (i, v) } else { best },
        );
    let mut x_b = eigen.eigenvectors.column(largest).into_owned().normalize();
    let offset = rail_mean[1] - rail_mean[0];
    let across = offset - offset.dot(&x_b) * x_b;
    if !(across.norm() > 1e-6) || rail_count.contains(&0) {
        return Err(IdentifyError::DegenerateRails {
            reason: "the joint centres of the two rails lie on one line".to_string(),
        });
    }
    let y_b = across.normalize();
    let mut z_b = x_b.cross(&y_b);
    let mean_u_z: f64 = photos
        .iter()
        .flat_map(|p| p.bars.iter())
        .map(|b| b.axis_in_cam.dir.dot(&z_b))
        .sum();
    if mean_u_z > 0.0 {
        x_b = -x_b;
        z_b = -z_b;
    }
    let rail_sq: f64 = centres
        .iter()
        .map(|&(leg, _, c)| {
            let d = c.coords - rail_mean[rail_of(leg)];
            (d - d.dot(&x_b) * x_b).norm_squared()
        })
        .sum();
    Ok(([x_b, y_b, z_b], (rail_sq / centres.len() as f64).sqrt()))
}

/// The joint centres `(leg, q, A)`, a one-bar group's moved by its bar's offset in the base
/// frame `axes` (the sphere centre is `A + s·w_j·e_j`); without the legs' geometry a one-bar
/// group keeps its sphere centre.
fn joint_centres(
    groups: &[LockGroup],
    found: &[GroupCentre],
    axes: Option<&[Vector3<f64>; 3]>,
    legs: Option<&LegGeometry>,
) -> Vec<(usize, f64, Point3<f64>)> {
    groups
        .iter()
        .zip(found)
        .map(|(group, centre)| {
            let a = match (centre, axes, legs) {
                (GroupCentre::Both(a), _, _) => *a,
                (GroupCentre::One(side, p), Some(axes), Some(legs)) => {
                    let e = legs.bar_spacing_dir_in_base[group.actuator];
                    let e_in_cam = axes[0] * e.x + axes[1] * e.y + axes[2] * e.z;
                    p - e_in_cam * (side.sign() * legs.bar_half_spacing[group.actuator])
                }
                (GroupCentre::One(_, p), _, _) => *p,
            };
            (group.actuator, group.q_locked, a)
        })
        .collect()
}

/// One locked group's bar fits and its joint centre.
fn group_centre(
    photos: &[Photo],
    group: &LockGroup,
    legs: Option<&LegGeometry>,
) -> Result<(GroupReport, GroupCentre), IdentifyError> {
    let leg = group.actuator;
    let images: Vec<String> = group
        .photos
        .iter()
        .map(|&i| photos[i].image.clone())
        .collect();
    let mut side_points = Vec::with_capacity(2);
    let mut sides = Vec::with_capacity(2);
    for side in Side::BOTH {
        let lines: Vec<Line3> = group
            .photos
            .iter()
            .filter_map(|&i| photos[i].bar(leg, side))
            .map(|bar| bar.axis_in_cam)
            .collect();
        // With the legs' geometry a bar seen in fewer than two photos is left to the other.
        if legs.is_some() && lines.len() < 2 {
            continue;
        }
        let (point, rms, worst, condition) =
            nearest_point_to_lines(&lines).ok_or_else(|| IdentifyError::DegenerateLockGroup {
                actuator: leg + 1,
                q_locked: group.q_locked,
                side,
                images: images.clone(),
            })?;
        side_points.push((side, point));
        sides.push(CentreFit {
            side,
            lines: lines.len(),
            rms_distance_m: rms,
            worst_distance_m: worst,
            condition,
        });
    }
    let seen_in = |side: Side| crate::plan::seen_in_group(photos, group, leg, side);
    let centre = match side_points.as_slice() {
        [(_, a), (_, b)] => GroupCentre::Both(Point3::from((a.coords + b.coords) / 2.0)),
        [(side, p)] => GroupCentre::One(*side, *p),
        // Neither bar in two photos (a plan not made by `plan_with_legs`).
        _ => {
            return Err(IdentifyError::TooFewBarsInGroup {
                actuator: leg + 1,
                q_locked: group.q_locked,
                side: Side::Plus,
                seen: seen_in(Side::Plus),
                other_seen: seen_in(Side::Minus),
                images,
            })
        }
    };
    let report = GroupReport {
        actuator: leg + 1,
        q_locked: group.q_locked,
        images,
        sides,
        joint_centre_in_cam: [0.0; 3],
    };
    Ok((report, centre))
}

/// Runs step 1 on the planned groups; `legs` (when known) places the joint of a group whose
/// leg shows one bar only.
pub fn step1(
    photos: &[Photo],
    groups: &[LockGroup],
    legs: Option<&LegGeometry>,
) -> Result<Step1, IdentifyError> {
    let mut reports = Vec::with_capacity(groups.len());
    let mut found = Vec::with_capacity(groups.len());
    for group in groups {
        let (report, centre) = group_centre(photos, group, legs)?;
        reports.push(report);
        found.push(centre);
    }
    // The base frame from the joints, a one-bar group's sphere centre standing for its joint;
    // then again with those moved by the bar spacing in that frame.
    let (mut axes, mut rail_rms_m) = base_axes(photos, &joint_centres(groups, &found, None, legs))?;
    let mut centres = joint_centres(groups, &found, Some(&axes), legs);
    if found.iter().any(|c| matches!(c, GroupCentre::One(..))) {
        (axes, rail_rms_m) = base_axes(photos, &centres)?;
        centres = joint_centres(groups, &found, Some(&axes), legs);
    }
    let [x_b, y_b, z_b] = axes;
    for (report, (_, _, c)) in reports.iter_mut().zip(&centres) {
        report.joint_centre_in_cam = c.coords.into();
    }
    let mut a0_sum = [Vector3::zeros(); 4];
    let mut a0_count = [0usize; 4];
    for &(leg, q, c) in &centres {
        a0_sum[leg] += c.coords - q * x_b;
        a0_count[leg] += 1;
    }
    let a0_in_cam = std::array::from_fn(|j| Point3::from(a0_sum[j] / a0_count[j] as f64));
    Ok(Step1 {
        x_b_in_cam: x_b,
        y_b_in_cam: y_b,
        z_b_in_cam: z_b,
        a0_in_cam,
        report: Step1Report {
            groups: reports,
            rail_rms_m,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_through_one_point_meet_there() {
        let p = Point3::new(0.1, -0.2, 1.2);
        let lines: Vec<Line3> = [
            Vector3::new(0.3, 0.4, -0.8),
            Vector3::new(-0.2, 0.5, -0.7),
            Vector3::new(0.1, -0.3, -0.9),
        ]
        .iter()
        .map(|u| Line3::new(p + 0.7 * u, *u).unwrap())
        .collect();
        let (found, rms, _, condition) = nearest_point_to_lines(&lines).unwrap();
        assert!((found - p).norm() < 1e-14, "{found}");
        assert!(rms < 1e-14 && condition < 10.0);
    }

    #[test]
    fn parallel_lines_are_degenerate() {
        let u = Vector3::new(0.0, 0.6, -0.8);
        let lines = [
            Line3::new(Point3::new(0.0, 0.0, 1.0), u).unwrap(),
            Line3::new(Point3::new(0.1, 0.0, 1.0), u).unwrap(),
        ];
        assert!(nearest_point_to_lines(&lines).is_none());
    }
}
