//! A pinhole camera with OpenCV's distortion model, in pure Rust.
//!
//! For a point `(X, Y, Z)` in the camera frame (x right, y down, z forward), OpenCV's model
//! (`calib3d` documentation, "Detailed description"):
//!
//! ```text
//! x = X/Z, y = Y/Z, r² = x² + y²
//! R  = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)
//! x″ = x R + 2 p1 x y + p2 (r² + 2x²)
//! y″ = y R + p1 (r² + 2y²) + 2 p2 x y
//! u  = fx x″ + cx,  v = fy y″ + cy
//! ```
//!
//! Pixel `(0, 0)` is the centre of the top-left pixel. [`Camera::unproject`] inverts the
//! distortion by Newton's method to a residual below 1e-14 (normalised), far below OpenCV's
//! `undistortPoints` with its default 5 fixed-point iterations. The distortion polynomial folds
//! back outside the field of view (the radial map `r ↦ r R(r²)` stops increasing), so a point
//! far outside the image can project inside it: [`Camera::project`] refuses points beyond the
//! fold ([`Camera::valid_radius`]).
//!
//! Not modelled: OpenCV's thin-prism (s1–s4) and tilted-sensor (τx, τy) terms.

#![warn(missing_docs)]

mod compare;

pub use compare::{
    compare_models, compare_models_at, covered_grid, projection_uncertainty, ModelComparison,
    PixelDifference, PixelUncertainty,
};

use nalgebra::{DMatrix, Matrix2, Matrix2x3, Point3, Vector2, Vector3};

/// Number of intrinsic parameters: `fx fy cx cy` and 5 or 8 distortion coefficients.
pub fn param_count(distortion_len: usize) -> usize {
    4 + distortion_len
}

/// Names of the intrinsic parameters in the order of [`Camera::params`].
pub const PARAM_NAMES: [&str; 12] = [
    "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6",
];

/// A camera's intrinsics (OpenCV's model above) plus the fold-back limit of its distortion.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Focal length along x (image columns), px.
    pub fx: f64,
    /// Focal length along y (image rows), px.
    pub fy: f64,
    /// Principal point x, px (pixel `(0, 0)` is the centre of the top-left pixel).
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// `k1 k2 p1 p2 k3` or `k1 k2 p1 p2 k3 k4 k5 k6` (OpenCV's order).
    dist: Vec<f64>,
    valid_radius: f64,
}

/// Why a camera cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LensError {
    /// The distortion has another number of coefficients than 4, 5 or 8 (the number given).
    #[error("distortion must have 4, 5 or 8 coefficients (OpenCV order k1 k2 p1 p2 [k3 [k4 k5 k6]]), got {0}")]
    DistortionLength(usize),
    /// The covariance is not `params × params`.
    #[error("the intrinsics' covariance is {rows}×{cols} for {params} intrinsics (fx fy cx cy and the distortion coefficients)")]
    CovarianceShape {
        /// Its rows.
        rows: usize,
        /// Its columns (the longest row, for a file's ragged rows).
        cols: usize,
        /// The camera's number of intrinsics ([`param_count`]).
        params: usize,
    },
    /// A focal length not positive, or an intrinsic not finite.
    #[error("intrinsic {name} = {value} is not usable: {reason}")]
    Intrinsic {
        /// Which: `fx`, `fy`, `cx`, `cy` or `dist`.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What is wrong with it.
        reason: &'static str,
    },
}

/// A camera with what is known of its intrinsics' uncertainty: the one camera value the
/// stages hand each other (the board calibration's result, the refinement's prior, the limb
/// stage's camera), converted to and from files at the file boundary only.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibratedCamera {
    /// The intrinsics.
    pub camera: Camera,
    /// Covariance of [`Camera::params`], in that order (px² in the `fx fy cx cy` block, px in
    /// its cross terms with the distortion, unitless in the distortion block); `None` when the
    /// intrinsics are taken as exact.
    pub covariance: Option<DMatrix<f64>>,
}

impl CalibratedCamera {
    /// A camera and the covariance of its [`Camera::params`] (`n × n`, `n` = 9 or 12).
    pub fn new(camera: Camera, covariance: Option<DMatrix<f64>>) -> Result<Self, LensError> {
        let n = camera.params().len();
        if let Some(c) = &covariance {
            if c.nrows() != n || c.ncols() != n {
                return Err(LensError::CovarianceShape {
                    rows: c.nrows(),
                    cols: c.ncols(),
                    params: n,
                });
            }
        }
        Ok(CalibratedCamera { camera, covariance })
    }

    /// Standard deviations of [`Camera::params`] from the covariance; zeros when exact.
    pub fn std(&self) -> Vec<f64> {
        match &self.covariance {
            Some(c) => (0..c.nrows()).map(|i| c[(i, i)].max(0.0).sqrt()).collect(),
            None => vec![0.0; self.camera.params().len()],
        }
    }
}

/// Largest normalised radius searched for the distortion's fold (about 84° off axis).
const MAX_SEARCH_RADIUS: f64 = 10.0;

impl Camera {
    /// A camera from intrinsics; `dist` in OpenCV order with 4, 5 or 8 coefficients (4 means
    /// `k3 = 0`).
    pub fn new(
        width: u32,
        height: u32,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        dist: &[f64],
    ) -> Result<Camera, LensError> {
        let dist: Vec<f64> = match dist.len() {
            4 => [dist, &[0.0]].concat(),
            5 | 8 => dist.to_vec(),
            n => return Err(LensError::DistortionLength(n)),
        };
        for (name, value) in [("fx", fx), ("fy", fy)] {
            if !(value > 0.0 && value.is_finite()) {
                return Err(LensError::Intrinsic {
                    name,
                    value,
                    reason: "a focal length must be a positive number of pixels",
                });
            }
        }
        for (name, value) in [("cx", cx), ("cy", cy)] {
            if !value.is_finite() {
                return Err(LensError::Intrinsic {
                    name,
                    value,
                    reason: "not finite",
                });
            }
        }
        if let Some(&value) = dist.iter().find(|v| !v.is_finite()) {
            return Err(LensError::Intrinsic {
                name: "dist",
                value,
                reason: "not finite",
            });
        }
        let mut camera = Camera {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            dist,
            valid_radius: MAX_SEARCH_RADIUS,
        };
        camera.valid_radius = camera.find_fold();
        Ok(camera)
    }

    /// The focal length (px) that turns normalized image coordinates into pixel distances:
    /// the geometric mean `√(fx·fy)`.
    pub fn focal_px(&self) -> f64 {
        (self.fx * self.fy).sqrt()
    }

    /// The distortion coefficients, OpenCV order (5 or 8).
    pub fn dist(&self) -> &[f64] {
        &self.dist
    }

    /// `(fx, fy, cx, cy, k1, …)`: the parameter vector of the Jacobians.
    pub fn params(&self) -> Vec<f64> {
        let mut p = vec![self.fx, self.fy, self.cx, self.cy];
        p.extend_from_slice(&self.dist);
        p
    }

    /// The camera with parameters `params` (same layout as [`Camera::params`], same image
    /// size); panics if `params` holds fewer than 4 values.
    pub fn with_params(&self, params: &[f64]) -> Result<Camera, LensError> {
        Camera::new(
            self.width,
            self.height,
            params[0],
            params[1],
            params[2],
            params[3],
            &params[4..],
        )
    }

    /// Undistorted normalised radius beyond which the radial distortion folds back (10, the
    /// searched limit, when it does not fold before).
    pub fn valid_radius(&self) -> f64 {
        self.valid_radius
    }

    fn radial(&self, r2: f64) -> (f64, f64, f64, f64) {
        let d = &self.dist;
        let (k1, k2, k3) = (d[0], d[1], d[4]);
        let (k4, k5, k6) = if d.len() == 8 {
            (d[5], d[6], d[7])
        } else {
            (0.0, 0.0, 0.0)
        };
        let num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6));
        let dnum = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3);
        let dden = k4 + r2 * (2.0 * k5 + 3.0 * r2 * k6);
        (num, den, dnum, dden)
    }

    /// First radius where `d/dr (r R(r²)) ≤ 0` or the rational denominator vanishes.
    fn find_fold(&self) -> f64 {
        let steps = 20_000;
        let mut previous = 0.0;
        for i in 1..=steps {
            let r = MAX_SEARCH_RADIUS * i as f64 / steps as f64;
            let (num, den, _, _) = self.radial(r * r);
            if den <= 1e-9 {
                return r;
            }
            let g = r * num / den;
            if g <= previous {
                return r - MAX_SEARCH_RADIUS / steps as f64;
            }
            previous = g;
        }
        MAX_SEARCH_RADIUS
    }

    /// Distorted normalised coordinates `(x″, y″)` of undistorted ones `(x, y)`, and the 2×2
    /// Jacobian `∂(x″, y″)/∂(x, y)`.
    pub fn distort(&self, xy: Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let (x, y) = (xy.x, xy.y);
        let d = &self.dist;
        let (p1, p2) = (d[2], d[3]);
        let r2 = x * x + y * y;
        let (num, den, dnum, dden) = self.radial(r2);
        let radial = num / den;
        let dradial = (dnum * den - num * dden) / (den * den);
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let j = Matrix2::new(
            radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x,
            2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y,
            2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y,
            radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x,
        );
        (Vector2::new(xd, yd), j)
    }

    /// Derivatives of the distorted coordinates with respect to the distortion coefficients
    /// (2 × 5 or 2 × 8).
    fn distort_by_coefficients(&self, xy: Vector2<f64>) -> DMatrix<f64> {
        let (x, y) = (xy.x, xy.y);
        let r2 = x * x + y * y;
        let (num, den, _, _) = self.radial(r2);
        let n = self.dist.len();
        let mut j = DMatrix::zeros(2, n);
        let powers = [r2, r2 * r2, r2 * r2 * r2];
        // k1, k2, k3 at columns 0, 1, 4.
        for (column, power) in [0usize, 1, 4].into_iter().zip(powers) {
            j[(0, column)] = x * power / den;
            j[(1, column)] = y * power / den;
        }
        j[(0, 2)] = 2.0 * x * y;
        j[(1, 2)] = r2 + 2.0 * y * y;
        j[(0, 3)] = r2 + 2.0 * x * x;
        j[(1, 3)] = 2.0 * x * y;
        if n == 8 {
            for (column, power) in [5usize, 6, 7].into_iter().zip(powers) {
                j[(0, column)] = -x * num * power / (den * den);
                j[(1, column)] = -y * num * power / (den * den);
            }
        }
        j
    }

    /// Whether undistorted normalised coordinates lie inside the distortion's valid region
    /// (radius below [`Camera::valid_radius`]).
    pub fn in_valid_region(&self, xy: Vector2<f64>) -> bool {
        xy.norm() < self.valid_radius
    }

    /// Pixel of a point in the camera frame (m); `None` behind the camera (`z ≤ 0`) or beyond
    /// the fold.
    pub fn project(&self, p_in_cam: &Point3<f64>) -> Option<Vector2<f64>> {
        if !(p_in_cam.z > 0.0) {
            return None;
        }
        let xy = Vector2::new(p_in_cam.x / p_in_cam.z, p_in_cam.y / p_in_cam.z);
        if !self.in_valid_region(xy) {
            return None;
        }
        let (d, _) = self.distort(xy);
        Some(Vector2::new(
            self.fx * d.x + self.cx,
            self.fy * d.y + self.cy,
        ))
    }

    /// Pixel of a point in the camera frame, its Jacobian with respect to the point (2 × 3,
    /// px/m) and with respect to the parameters of [`Camera::params`] (2 × n); `None` where
    /// [`Camera::project`] is.
    pub fn project_with_jacobians(
        &self,
        p_in_cam: &Point3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>, DMatrix<f64>)> {
        let pixel = self.project(p_in_cam)?;
        let z = p_in_cam.z;
        let xy = Vector2::new(p_in_cam.x / z, p_in_cam.y / z);
        let (d, j_dist) = self.distort(xy);
        let j_xy_point = Matrix2x3::new(1.0 / z, 0.0, -xy.x / z, 0.0, 1.0 / z, -xy.y / z);
        let focal = Matrix2::new(self.fx, 0.0, 0.0, self.fy);
        let j_point = focal * j_dist * j_xy_point;
        let n = param_count(self.dist.len());
        let mut j_params = DMatrix::zeros(2, n);
        j_params[(0, 0)] = d.x;
        j_params[(1, 1)] = d.y;
        j_params[(0, 2)] = 1.0;
        j_params[(1, 3)] = 1.0;
        let j_coefficients = self.distort_by_coefficients(xy);
        for k in 0..self.dist.len() {
            j_params[(0, 4 + k)] = self.fx * j_coefficients[(0, k)];
            j_params[(1, 4 + k)] = self.fy * j_coefficients[(1, k)];
        }
        Some((pixel, j_point, j_params))
    }

    /// Undistorted normalised coordinates `(x, y)` of a pixel (the ray is `(x, y, 1)`), by
    /// Newton's method; `None` when it does not converge inside the valid region.
    pub fn undistort_normalized(&self, pixel: Vector2<f64>) -> Option<Vector2<f64>> {
        let target = Vector2::new((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy);
        if !target.iter().all(|v| v.is_finite()) {
            return None;
        }
        let mut xy = target;
        for _ in 0..100 {
            let (d, j) = self.distort(xy);
            let residual = d - target;
            if residual.norm() < 1e-14 {
                return self.in_valid_region(xy).then_some(xy);
            }
            let step = j.lu().solve(&residual)?;
            xy -= step;
            // Keep inside the valid region: the map folds beyond it.
            let r = xy.norm();
            if r >= self.valid_radius {
                xy *= 0.99 * self.valid_radius / r;
            }
        }
        let (d, _) = self.distort(xy);
        ((d - target).norm() < 1e-10 && self.in_valid_region(xy)).then_some(xy)
    }

    /// Unit ray through a pixel, camera frame.
    pub fn unproject(&self, pixel: Vector2<f64>) -> Option<Vector3<f64>> {
        let xy = self.undistort_normalized(pixel)?;
        Some(Vector3::new(xy.x, xy.y, 1.0).normalize())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Unproject then project must return the pixel to this (px, worst case).
    const ROUND_TRIP_TOLERANCE_PX: f64 = 1e-6;

    /// A 3.6 mm lens on a 1024×768 sensor with visible barrel distortion.
    pub(crate) fn wide() -> Camera {
        Camera::new(
            1024,
            768,
            780.0,
            781.0,
            511.5,
            383.5,
            &[-0.30, 0.10, 0.0005, -0.0003, -0.015],
        )
        .unwrap()
    }

    fn rational() -> Camera {
        Camera::new(
            1024,
            768,
            900.0,
            900.0,
            515.0,
            380.0,
            &[0.5, -0.1, 0.001, 0.0005, 0.0, 0.8, 0.05, 0.0],
        )
        .unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(5000))]
        #[test]
        fn unproject_inverts_project_over_the_whole_image(u in -0.5f64..1023.5, v in -0.5f64..767.5) {
            for camera in [wide(), rational()] {
                let pixel = Vector2::new(u, v);
                let ray = camera.unproject(pixel).unwrap();
                let back = camera.project(&Point3::from(ray * 2.0)).unwrap();
                prop_assert!((back - pixel).norm() <= ROUND_TRIP_TOLERANCE_PX, "{pixel} -> {back}");
            }
        }
    }

    #[test]
    fn jacobians_match_finite_differences() {
        for camera in [wide(), rational()] {
            let p = Point3::new(0.31, -0.22, 1.1);
            let (_, j_point, j_params) = camera.project_with_jacobians(&p).unwrap();
            let h = 1e-6;
            for k in 0..3 {
                let mut plus = p;
                plus[k] += h;
                let mut minus = p;
                minus[k] -= h;
                let numeric =
                    (camera.project(&plus).unwrap() - camera.project(&minus).unwrap()) / (2.0 * h);
                assert!(
                    (numeric - j_point.column(k)).norm() < 1e-5,
                    "point {k}: {numeric} vs {}",
                    j_point.column(k)
                );
            }
            let params = camera.params();
            for k in 0..params.len() {
                let step = 1e-6 * params[k].abs().max(1.0);
                let mut plus = params.clone();
                plus[k] += step;
                let mut minus = params.clone();
                minus[k] -= step;
                let numeric = (camera.with_params(&plus).unwrap().project(&p).unwrap()
                    - camera.with_params(&minus).unwrap().project(&p).unwrap())
                    / (2.0 * step);
                let analytic = Vector2::new(j_params[(0, k)], j_params[(1, k)]);
                assert!(
                    (numeric - analytic).norm() < 1e-4 * analytic.norm().max(1.0),
                    "{}: {numeric} vs {analytic}",
                    PARAM_NAMES[k]
                );
            }
        }
    }

    #[test]
    fn points_beyond_the_fold_do_not_project() {
        // k1 = −0.3 folds back at r ≈ 1.72 (60° off axis): a point at 79° off axis must be
        // refused, not mapped back into the image.
        let camera = wide();
        assert!(
            camera.valid_radius() < 2.0,
            "fold at {}",
            camera.valid_radius()
        );
        let far = Point3::new(5.0, 0.0, 1.0);
        assert!(camera.project(&far).is_none());
        assert!(camera.project(&Point3::new(0.1, 0.0, -1.0)).is_none());
        // A pinhole camera has no fold within the searched range.
        let pinhole = Camera::new(640, 480, 500.0, 500.0, 320.0, 240.0, &[0.0; 5]).unwrap();
        assert_eq!(pinhole.valid_radius(), MAX_SEARCH_RADIUS);
    }

    #[test]
    fn bad_intrinsics_are_errors() {
        assert!(Camera::new(10, 10, -1.0, 1.0, 0.0, 0.0, &[0.0; 5]).is_err());
        assert!(Camera::new(10, 10, 1.0, 1.0, 0.0, 0.0, &[0.0; 6]).is_err());
        assert!(Camera::new(10, 10, 1.0, 1.0, f64::NAN, 0.0, &[0.0; 5]).is_err());
    }
}
