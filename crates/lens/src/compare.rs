//! Comparing camera models the way mrcal does, and the projection uncertainty of a model.
//!
//! Two models of one camera can differ by a small rotation of the camera frame that board data
//! cannot pin down (a shift of the principal point is nearly a rotation). [`compare_models`]
//! unprojects each pixel of a grid with model a, rotates the ray by the rotation `R` that best
//! aligns the models, projects it with model b, and reports the pixel differences:
//! `d(q) = π_b(R π_a⁻¹(q)) − q`, `R = argmin Σ |d(q)|²` over the grid (the area the calibration
//! data covered).
//!
//! [`projection_uncertainty`] propagates the intrinsics' covariance `Σ_θ` through the same
//! comparison, to first order: with `J_θ(q) = ∂π(v_q; θ)/∂θ` at the fixed ray `v_q`, and
//! `J_R(q) = ∂π(exp([ω]×) v_q)/∂ω = J_point(q) (−[v_q]×)`, the rotation fitted over the grid
//! absorbs `δω = −(J_Rᵀ J_R)⁻¹ J_Rᵀ J_θ δθ`, so the difference at a pixel q is
//! `M_q δθ`, `M_q = J_θ(q) − J_R(q) (J_Rᵀ J_R)⁻¹ J_Rᵀ J_θ`, with covariance `C_q = M_q Σ_θ M_qᵀ`.
//! Reported per pixel: `√λmax(C_q)`; over the grid: `√(mean tr C_q)`, the RMS difference to the
//! truth that a model with this covariance should show.

use legcal_lsq::{numeric_jacobian, solve, Options};
use nalgebra::{DMatrix, DVector, Matrix2, Point3, Rotation3, Vector2, Vector3};

use crate::Camera;

/// How far two models project apart after the best rotation.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelComparison {
    /// RMS over the grid of the pixel difference `|d(q)|`, px.
    pub rms_px: f64,
    /// Largest `|d(q)|` over the grid, px.
    pub worst_px: f64,
    /// Angle of the aligning rotation, degrees.
    pub rotation_deg: f64,
    /// Grid pixels compared (those that unproject in model a and project in model b).
    pub points: usize,
}

/// Compares two models over `grid` (pixels of model a). `None` when no grid pixel unprojects
/// and projects in both models.
pub fn compare_models(a: &Camera, b: &Camera, grid: &[Vector2<f64>]) -> Option<ModelComparison> {
    compare_models_at(a, b, grid, &[]).map(|(comparison, _)| comparison)
}

/// The difference of two models at one pixel, after the rotation fitted over the grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelDifference {
    /// The query pixel (model a), px.
    pub pixel: Vector2<f64>,
    /// `|d(q)|`, px.
    pub difference_px: f64,
}

/// [`compare_models`], and `|d(q)|` at each of `queries` with the rotation fitted over `grid`
/// (queries that do not unproject in a or project in b are left out).
pub fn compare_models_at(
    a: &Camera,
    b: &Camera,
    grid: &[Vector2<f64>],
    queries: &[Vector2<f64>],
) -> Option<(ModelComparison, Vec<PixelDifference>)> {
    let pairs_of = |pixels: &[Vector2<f64>]| -> Vec<(Vector2<f64>, Vector3<f64>)> {
        pixels
            .iter()
            .filter_map(|&q| Some((q, a.unproject(q)?)))
            .filter(|(_, ray)| b.project(&Point3::from(*ray)).is_some())
            .collect()
    };
    let pairs = pairs_of(grid);
    if pairs.is_empty() {
        return None;
    }
    let differences = |omega: &DVector<f64>| -> Option<DVector<f64>> {
        let rotation = Rotation3::from_scaled_axis(Vector3::new(omega[0], omega[1], omega[2]));
        let mut r = DVector::zeros(2 * pairs.len());
        for (i, (q, ray)) in pairs.iter().enumerate() {
            let d = b.project(&Point3::from(rotation * ray))? - q;
            r[2 * i] = d.x;
            r[2 * i + 1] = d.y;
        }
        Some(r)
    };
    let model = |omega: &DVector<f64>| {
        let r = differences(omega)?;
        let j = numeric_jacobian(differences, omega, &[1e-7; 3])?;
        Some((r, j))
    };
    let solution = solve(DVector::zeros(3), model, &Options::default());
    let r = differences(&solution.x)?;
    let per_point: Vec<f64> = (0..pairs.len())
        .map(|i| Vector2::new(r[2 * i], r[2 * i + 1]).norm())
        .collect();
    let omega = Vector3::new(solution.x[0], solution.x[1], solution.x[2]);
    let rotation = Rotation3::from_scaled_axis(omega);
    let at_queries = pairs_of(queries)
        .into_iter()
        .filter_map(|(q, ray)| {
            Some(PixelDifference {
                pixel: q,
                difference_px: (b.project(&Point3::from(rotation * ray))? - q).norm(),
            })
        })
        .collect();
    let comparison = ModelComparison {
        rms_px: (per_point.iter().map(|d| d * d).sum::<f64>() / per_point.len() as f64).sqrt(),
        worst_px: per_point.iter().fold(0.0f64, |m, &d| m.max(d)),
        rotation_deg: omega.norm().to_degrees(),
        points: pairs.len(),
    };
    Some((comparison, at_queries))
}

/// Centres of the `cell_px`-sized cells of the image that hold at least one of `pixels`: the
/// area the calibration data covered, on which models are compared.
pub fn covered_grid(
    pixels: &[Vector2<f64>],
    width: u32,
    height: u32,
    cell_px: f64,
) -> Vec<Vector2<f64>> {
    let columns = (width as f64 / cell_px).ceil() as usize;
    let rows = (height as f64 / cell_px).ceil() as usize;
    let mut covered = vec![false; columns * rows];
    for p in pixels {
        let (c, r) = ((p.x / cell_px).floor(), (p.y / cell_px).floor());
        if c >= 0.0 && r >= 0.0 && (c as usize) < columns && (r as usize) < rows {
            covered[r as usize * columns + c as usize] = true;
        }
    }
    (0..rows * columns)
        .filter(|&i| covered[i])
        .map(|i| {
            let (c, r) = ((i % columns) as f64, (i / columns) as f64);
            Vector2::new(
                ((c + 0.5) * cell_px).min(width as f64 - 1.0),
                ((r + 0.5) * cell_px).min(height as f64 - 1.0),
            )
        })
        .collect()
}

/// The projection uncertainty at one pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelUncertainty {
    /// The query pixel, px.
    pub pixel: Vector2<f64>,
    /// `√λmax` of the 2×2 covariance of the projection, px.
    pub sigma_px: f64,
}

/// `J_θ` and `J_R` at a pixel (2 × n and 2 × 3).
fn jacobians_at(camera: &Camera, q: Vector2<f64>) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let ray = camera.unproject(q)?;
    let (_, j_point, j_params) = camera.project_with_jacobians(&Point3::from(ray))?;
    let j_rotation = j_point * (-ray.cross_matrix());
    Some((
        j_params,
        DMatrix::from_column_slice(2, 3, j_rotation.as_slice()),
    ))
}

/// Projection uncertainty of `camera` with intrinsics covariance `covariance` (n × n, the
/// layout of [`Camera::params`]) at each of `queries`, the rotation being fitted over `grid`.
/// Returns the per-query uncertainty (queries that do not unproject are left out) and
/// `√(mean tr C_q)` over the grid, px; `None` for a covariance of the wrong shape, fewer than
/// two usable grid pixels, or a grid that does not determine the rotation.
pub fn projection_uncertainty(
    camera: &Camera,
    covariance: &DMatrix<f64>,
    grid: &[Vector2<f64>],
    queries: &[Vector2<f64>],
) -> Option<(Vec<PixelUncertainty>, f64)> {
    let n = camera.params().len();
    if covariance.shape() != (n, n) {
        return None;
    }
    let rows: Vec<(DMatrix<f64>, DMatrix<f64>)> = grid
        .iter()
        .filter_map(|&q| jacobians_at(camera, q))
        .collect();
    if rows.len() < 2 {
        return None;
    }
    let mut a = DMatrix::zeros(2 * rows.len(), 3);
    let mut b = DMatrix::zeros(2 * rows.len(), n);
    for (i, (j_params, j_rotation)) in rows.iter().enumerate() {
        a.view_mut((2 * i, 0), (2, 3)).copy_from(j_rotation);
        b.view_mut((2 * i, 0), (2, n)).copy_from(j_params);
    }
    let ata = a.transpose() * &a;
    let absorbed = ata.cholesky()?.solve(&(a.transpose() * &b));
    let covariance_at = |j_params: &DMatrix<f64>, j_rotation: &DMatrix<f64>| -> Matrix2<f64> {
        let m = j_params - j_rotation * &absorbed;
        let c = &m * covariance * m.transpose();
        Matrix2::new(c[(0, 0)], c[(0, 1)], c[(1, 0)], c[(1, 1)])
    };
    let mean_trace = rows
        .iter()
        .map(|(jp, jr)| covariance_at(jp, jr).trace())
        .sum::<f64>()
        / rows.len() as f64;
    let per_query = queries
        .iter()
        .filter_map(|&q| {
            let (jp, jr) = jacobians_at(camera, q)?;
            let c = covariance_at(&jp, &jr);
            let largest = c.symmetric_eigenvalues().max().max(0.0);
            Some(PixelUncertainty {
                pixel: q,
                sigma_px: largest.sqrt(),
            })
        })
        .collect();
    Some((per_query, mean_trace.max(0.0).sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(camera: &Camera) -> Vec<Vector2<f64>> {
        let mut g = Vec::new();
        for i in 0..16 {
            for k in 0..12 {
                g.push(Vector2::new(
                    (i as f64 + 0.5) * camera.width as f64 / 16.0,
                    (k as f64 + 0.5) * camera.height as f64 / 12.0,
                ));
            }
        }
        g
    }

    fn camera() -> Camera {
        Camera::new(
            1024,
            768,
            780.0,
            780.0,
            511.5,
            383.5,
            &[-0.30, 0.10, 0.0005, -0.0003, -0.015],
        )
        .unwrap()
    }

    #[test]
    fn a_model_matches_itself_and_a_rotation_is_absorbed() {
        let a = camera();
        let same = compare_models(&a, &a, &grid(&a)).unwrap();
        assert!(same.rms_px < 1e-9, "{same:?}");
        // A principal-point shift of 2 px is almost a rotation: the residual is far below 2 px.
        let mut params = a.params();
        params[2] += 2.0;
        let shifted = a.with_params(&params).unwrap();
        let c = compare_models(&a, &shifted, &grid(&a)).unwrap();
        assert!(c.rms_px < 0.5 && c.rotation_deg > 0.1, "{c:?}");
        // A focal-length change is not a rotation.
        let mut params = a.params();
        params[0] += 4.0;
        params[1] += 4.0;
        let zoomed = a.with_params(&params).unwrap();
        let c = compare_models(&a, &zoomed, &grid(&a)).unwrap();
        assert!(c.rms_px > 1.0, "{c:?}");
    }

    #[test]
    fn differences_at_queries_are_those_of_the_grid_fit() {
        // Queried at the grid itself, the per-pixel differences have the comparison's RMS.
        let a = camera();
        let mut params = a.params();
        params[0] += 3.0;
        params[4] += 0.01;
        let b = a.with_params(&params).unwrap();
        let g = grid(&a);
        let (c, at) = compare_models_at(&a, &b, &g, &g).unwrap();
        assert_eq!(at.len(), g.len());
        let rms =
            (at.iter().map(|d| d.difference_px.powi(2)).sum::<f64>() / at.len() as f64).sqrt();
        assert!((rms - c.rms_px).abs() < 1e-9, "{rms} against {c:?}");
        assert!(c.rms_px > 0.5, "{c:?}");
    }

    #[test]
    fn uncertainty_of_a_pure_focal_error_is_its_image_effect() {
        // σ(fx) = σ(fy) = 1 px, fully correlated: the edges move by about (r/f)·1 px.
        let a = camera();
        let n = a.params().len();
        let mut covariance = DMatrix::zeros(n, n);
        covariance[(0, 0)] = 1.0;
        covariance[(1, 1)] = 1.0;
        covariance[(0, 1)] = 1.0;
        covariance[(1, 0)] = 1.0;
        let centre = Vector2::new(511.5, 383.5);
        let edge = Vector2::new(1000.0, 383.5);
        let (u, rms) = projection_uncertainty(&a, &covariance, &grid(&a), &[centre, edge]).unwrap();
        assert!(u[0].sigma_px < 0.05, "{u:?}");
        assert!(u[1].sigma_px > 0.4 && u[1].sigma_px < 1.0, "{u:?}");
        assert!(rms > 0.1 && rms < 1.0, "{rms}");
    }
}
