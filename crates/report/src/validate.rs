//! The paper's validation checks (Renaud et al. 2004, section 5, Tables 3 and 4).
//!
//! Displacements. A board fixed to plate part a moves with `C_a` (the parts only translate), so
//! between poses i and k its origin moves by `|C_a(q_k) − C_a(q_i)|` in the direct model
//! (`legcal_model::direct`) and by `|o_k − o_i|` as measured (board origin in the camera frame,
//! from its corners and the calibrated camera). The gap is model minus measured, for
//! consecutive poses with a board found. Neither side needs the camera's pose in the base frame
//! or where the board sits on the plate.
//!
//! Straightness. The encoder readings recorded while the plate followed a straight ruler,
//! through the direct model, should give points on a line: the deviation from the best line
//! (principal direction of the points) shows what the parameters get wrong.

use legcal_model::{direct, Joints, Params};
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// The plate board seen in one leg photo.
#[derive(Clone, Debug)]
pub struct PlateBoardSighting {
    /// The photo.
    pub image: String,
    /// Its encoder readings (m).
    pub q: Joints,
    /// Board origin, camera frame (m).
    pub origin_in_cam: Point3<f64>,
    /// Reprojection RMS of the board's pose (px).
    pub rms_px: f64,
    /// Covariance of `origin_in_cam` from the corner residuals (m²).
    pub origin_covariance: Matrix3<f64>,
}

/// One displacement: measured, and per parameter set the model's and the gap.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Displacement {
    /// The photo the plate moves from.
    pub from: String,
    /// The photo it moves to.
    pub to: String,
    /// The board origin's measured displacement `|o_k − o_i|` (m).
    pub measured_m: f64,
    /// Standard deviation of `measured_m` from the two board poses' covariances (m).
    pub measured_std_m: f64,
    /// Model minus measured, per parameter set (the order of [`DisplacementTable::models`]).
    pub gaps_m: Vec<f64>,
}

/// The displacement check for several parameter sets.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DisplacementTable {
    /// The parameter sets' names (`a priori`, `four steps`, `refined`, `truth`, …).
    pub models: Vec<String>,
    /// Consecutive sightings' displacements.
    pub rows: Vec<Displacement>,
    /// Per model: RMS |gap| (m).
    pub rms_m: Vec<f64>,
    /// Per model: largest |gap| (m).
    pub worst_m: Vec<f64>,
    /// The RMS gap the board measurement's own noise explains (m): a model cannot do better.
    pub noise_rms_m: f64,
}

impl DisplacementTable {
    /// RMS and largest difference between two models' displacements (m), e.g. a model against
    /// the ground truth of a synthetic set: the measurement's noise cancels.
    pub fn between(&self, model: &str, reference: &str) -> Option<(f64, f64)> {
        let a = self.models.iter().position(|m| m == model)?;
        let b = self.models.iter().position(|m| m == reference)?;
        let differences: Vec<f64> = self
            .rows
            .iter()
            .map(|r| r.gaps_m[a] - r.gaps_m[b])
            .collect();
        let n = differences.len().max(1) as f64;
        Some((
            (differences.iter().map(|d| d * d).sum::<f64>() / n).sqrt(),
            differences.iter().fold(0.0f64, |m, d| m.max(d.abs())),
        ))
    }
}

/// The sightings every parameter set can place, each with `C_a` per set.
fn reachable<'a>(
    sightings: &'a [PlateBoardSighting],
    models: &[Params],
) -> Vec<(&'a PlateBoardSighting, Vec<Point3<f64>>)> {
    sightings
        .iter()
        .filter_map(|s| {
            let centres: Option<Vec<Point3<f64>>> = models
                .iter()
                .map(|p| direct(p, &s.q).ok().map(|pose| pose.c_a_in_base))
                .collect();
            centres.map(|c| (s, c))
        })
        .collect()
}

/// Gaps between measured and modelled displacements of consecutive sightings. Sightings whose
/// pose the model cannot reach for some parameter set are left out of every row (so that all
/// models are compared on the same displacements). `None` with fewer than two usable sightings.
pub fn displacement_gaps(
    sightings: &[PlateBoardSighting],
    models: &[(&str, Params)],
) -> Option<DisplacementTable> {
    let params: Vec<Params> = models.iter().map(|(_, p)| *p).collect();
    let usable = reachable(sightings, &params);
    if usable.len() < 2 {
        return None;
    }
    let rows: Vec<Displacement> = usable
        .windows(2)
        .map(|w| {
            let (a, b) = (&w[0], &w[1]);
            let step = b.0.origin_in_cam - a.0.origin_in_cam;
            let measured_m = step.norm();
            let along = step / measured_m.max(1e-12);
            let variance = (along.transpose()
                * (a.0.origin_covariance + b.0.origin_covariance)
                * along)[(0, 0)];
            Displacement {
                from: a.0.image.clone(),
                to: b.0.image.clone(),
                measured_m,
                measured_std_m: variance.max(0.0).sqrt(),
                gaps_m: (0..models.len())
                    .map(|m| (b.1[m] - a.1[m]).norm() - measured_m)
                    .collect(),
            }
        })
        .collect();
    let n = rows.len() as f64;
    let rms_m = (0..models.len())
        .map(|m| (rows.iter().map(|r| r.gaps_m[m].powi(2)).sum::<f64>() / n).sqrt())
        .collect();
    let worst_m = (0..models.len())
        .map(|m| rows.iter().map(|r| r.gaps_m[m].abs()).fold(0.0, f64::max))
        .collect();
    let noise_rms_m = (rows.iter().map(|r| r.measured_std_m.powi(2)).sum::<f64>() / n).sqrt();
    Some(DisplacementTable {
        models: models.iter().map(|(name, _)| name.to_string()).collect(),
        rows,
        rms_m,
        worst_m,
        noise_rms_m,
    })
}

/// The displacement check across the line of sight, for several parameter sets with their
/// camera poses.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LateralTable {
    /// The parameter sets' names.
    pub models: Vec<String>,
    /// Displacements compared.
    pub displacements: usize,
    /// Per model: RMS norm of the gap across the line of sight (m).
    pub rms_m: Vec<f64>,
    /// Per model: largest norm of that gap (m).
    pub worst_m: Vec<f64>,
    /// What the board measurement's own noise explains (m).
    pub noise_rms_m: f64,
}

/// The displacement vectors' gaps across the line of sight. The board's depth is its weakest
/// coordinate (from its apparent size; ~0.7 mm here), its position across the line of sight
/// ~50× better. With each parameter set's `cam_from_base`, the model's displacement of `C_a`
/// turned into the camera frame is compared with the measured one, and the part of the
/// difference perpendicular to the mean viewing ray of the two sightings is kept (a 2-vector;
/// its norm is the gap). Same rows as [`displacement_gaps`].
pub fn lateral_gaps(
    sightings: &[PlateBoardSighting],
    models: &[(&str, Params, Isometry3<f64>)],
) -> Option<LateralTable> {
    let params: Vec<Params> = models.iter().map(|(_, p, _)| *p).collect();
    let usable = reachable(sightings, &params);
    if usable.len() < 2 {
        return None;
    }
    let mut gaps = vec![Vec::new(); models.len()];
    let mut noise2 = 0.0;
    for w in usable.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let measured = b.0.origin_in_cam - a.0.origin_in_cam;
        let ray = (a.0.origin_in_cam.coords + b.0.origin_in_cam.coords).normalize();
        let across = Matrix3::identity() - ray * ray.transpose();
        noise2 += (across * (a.0.origin_covariance + b.0.origin_covariance) * across).trace();
        for (m, (_, _, cam_from_base)) in models.iter().enumerate() {
            let model = cam_from_base.rotation * (b.1[m] - a.1[m]);
            gaps[m].push((across * (model - measured)).norm());
        }
    }
    let n = (usable.len() - 1) as f64;
    Some(LateralTable {
        models: models.iter().map(|(name, _, _)| name.to_string()).collect(),
        displacements: usable.len() - 1,
        rms_m: gaps
            .iter()
            .map(|g| (g.iter().map(|v| v * v).sum::<f64>() / n).sqrt())
            .collect(),
        worst_m: gaps
            .iter()
            .map(|g| g.iter().fold(0.0f64, |m, v| m.max(*v)))
            .collect(),
        noise_rms_m: (noise2 / n).sqrt(),
    })
}

/// Straightness of a recorded line through the direct model.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Straightness {
    /// The parameter set's name.
    pub model: String,
    /// Points of the line.
    pub points: usize,
    /// Length of the line covered (m).
    pub length_m: f64,
    /// RMS distance of the points from their best line (m).
    pub rms_m: f64,
    /// Largest distance of a point from that line (m).
    pub worst_m: f64,
}

/// Straightness of `rows` (encoder readings) through each parameter set; a set that cannot
/// reach some row gets `None`.
pub fn straightness(rows: &[Joints], models: &[(&str, Params)]) -> Vec<Option<Straightness>> {
    models
        .iter()
        .map(|(name, params)| {
            let points: Option<Vec<Vector3<f64>>> = rows
                .iter()
                .map(|q| direct(params, q).ok().map(|p| p.c_a_in_base.coords))
                .collect();
            let points = points?;
            if points.len() < 3 {
                return None;
            }
            let n = points.len() as f64;
            let mean = points.iter().sum::<Vector3<f64>>() / n;
            let scatter = points.iter().fold(Matrix3::zeros(), |m, p| {
                m + (p - mean) * (p - mean).transpose()
            });
            let eigen = scatter.symmetric_eigen();
            let direction = eigen
                .eigenvectors
                .column(eigen.eigenvalues.imax())
                .into_owned();
            let along: Vec<f64> = points.iter().map(|p| (p - mean).dot(&direction)).collect();
            let distances: Vec<f64> = points
                .iter()
                .zip(&along)
                .map(|(p, t)| ((p - mean) - direction * *t).norm())
                .collect();
            let (low, high) = along
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), t| {
                    (l.min(*t), h.max(*t))
                });
            Some(Straightness {
                model: name.to_string(),
                points: points.len(),
                length_m: high - low,
                rms_m: (distances.iter().map(|d| d * d).sum::<f64>() / n).sqrt(),
                worst_m: distances.iter().fold(0.0, |m, d| m.max(*d)),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use legcal_model::{inverse, Pose};

    fn truth() -> Params {
        Params::from_array([0.4985, 1.5675, 1.219, 2.7867, 0.1598, 0.1602, 1.0213])
    }

    fn joints_on_line(params: &Params, count: usize) -> Vec<Joints> {
        (0..count)
            .map(|i| {
                let t = i as f64 / (count - 1) as f64;
                let pose = Pose {
                    c_a_in_base: Point3::new(0.9 + 0.3 * t, 0.35 + 0.1 * t, -0.75 + 0.1 * t),
                    delta: 0.0,
                };
                inverse(params, &pose).unwrap()
            })
            .collect()
    }

    #[test]
    fn a_line_is_straight_through_the_true_parameters_only() {
        let truth = truth();
        let rows = joints_on_line(&truth, 11);
        let mut wrong = truth;
        wrong.q04 += 0.005;
        let results = straightness(&rows, &[("truth", truth), ("wrong", wrong)]);
        let (exact, off) = (results[0].as_ref().unwrap(), results[1].as_ref().unwrap());
        assert!(exact.worst_m < 1e-12, "{exact:?}");
        assert!((exact.length_m - 0.11f64.sqrt()).abs() < 1e-9);
        // 5 mm on q04 bends this 0.33 m line by micrometres: straightness is a weak check.
        assert!(off.worst_m > 1e-6, "{off:?}");
    }

    #[test]
    fn displacement_gaps_vanish_for_the_true_parameters() {
        let truth = truth();
        let rows = joints_on_line(&truth, 5);
        // A camera frame rotated and shifted; the board 3 cm off C_a.
        let cam_from_base =
            nalgebra::Isometry3::new(Vector3::new(0.1, 0.4, 0.9), Vector3::new(2.9, 0.1, -0.2));
        let sightings: Vec<PlateBoardSighting> = rows
            .iter()
            .enumerate()
            .map(|(i, q)| PlateBoardSighting {
                image: format!("legs/{i:04}.png"),
                q: *q,
                origin_in_cam: cam_from_base
                    * (direct(&truth, q).unwrap().c_a_in_base + Vector3::new(0.0, 0.03, -0.01)),
                rms_px: 0.05,
                origin_covariance: Matrix3::identity() * 1e-8,
            })
            .collect();
        let mut wrong = truth;
        wrong.h += 0.002;
        wrong.s -= 0.002;
        let table = displacement_gaps(&sightings, &[("truth", truth), ("wrong", wrong)]).unwrap();
        assert_eq!(table.rows.len(), 4);
        assert!(table.worst_m[0] < 1e-12, "{:?}", table.worst_m);
        assert!(table.rms_m[1] > 1e-5, "{:?}", table.rms_m);
        let (rms, worst) = table.between("wrong", "truth").unwrap();
        assert!((rms - table.rms_m[1]).abs() < 1e-12 && worst >= rms);
        let lateral = lateral_gaps(
            &sightings,
            &[
                ("truth", truth, cam_from_base),
                ("wrong", wrong, cam_from_base),
            ],
        )
        .unwrap();
        assert!(
            lateral.worst_m[0] < 1e-12 && lateral.rms_m[1] > 1e-6,
            "{lateral:?}"
        );
        // 0.1 mm per axis and board: a displacement's std is √2 × 0.1 mm.
        assert!(
            (table.noise_rms_m - 2f64.sqrt() * 1e-4).abs() < 1e-12,
            "{}",
            table.noise_rms_m
        );
    }
}
