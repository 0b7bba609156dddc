//! Intrinsics from detected boards: OpenCV's `calibrateCameraExtended`, view rejection, and the
//! full covariance of the intrinsics.
//!
//! Each calibration is OpenCV's run twice: from OpenCV's own start (distortion zero), and in
//! two stages (k3, and k4–k6 of the rational model, held at zero, then all free from that
//! result). Both minimise the same reprojection error and the lower is kept. Views that all lie
//! near the image border (a ChArUco board half out of view) can lead the direct run into a
//! minimum where k2 and k3 run away (k3 ≈ 2000, 4 px RMS, on one such rendered set of 20),
//! which the staged run avoids; where the direct run is fine both end at the same minimum.
//!
//! Rejection: after each calibration the per-view RMS reprojection errors are computed (with our
//! own camera model at OpenCV's solution); the worst view is dropped when its RMS exceeds
//! `outlier_factor` × the median view RMS and `outlier_floor_px`, and the calibration runs
//! again, while more than `min_views` views remain.
//!
//! Covariance. OpenCV reports only the standard deviations. With `J` the Jacobian of all corner
//! residuals with respect to the intrinsics θ and each view's pose (a left rotation increment δ
//! and the translation: `∂p/∂δ = −[R X]×`, `∂p/∂t = I`), `Cov θ` is the θ block of
//! `σ² (JᵀJ)⁻¹`, `σ² = Σr² / (m − n)` (m residuals, n unknowns): the marginal covariance, with
//! the poses' uncertainty accounted for.

use std::path::PathBuf;

use legcal_lens::{CalibratedCamera, Camera};
use nalgebra::{DMatrix, Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use opencv::core::{
    Mat, MatTraitConst, Point2f, Point3f, Size, TermCriteria, TermCriteria_Type, Vector,
};

use crate::detect::{BoardSpec, Detection};
use crate::{opencv_error, CameraError};

/// Choices of the calibration.
#[derive(Clone, Copy, Debug)]
pub struct CalibrationOptions {
    /// Fit OpenCV's rational model (k4–k6) too.
    pub rational: bool,
    /// A view is rejected only while more than this many views are used.
    pub min_views: usize,
    /// A view whose RMS exceeds this multiple of the median view RMS…
    pub outlier_factor: f64,
    /// …and this many pixels is rejected.
    pub outlier_floor_px: f64,
}

impl Default for CalibrationOptions {
    fn default() -> CalibrationOptions {
        CalibrationOptions {
            rational: false,
            min_views: 5,
            outlier_factor: 3.0,
            outlier_floor_px: 0.5,
        }
    }
}

/// One view's part in the calibration.
#[derive(Clone, Debug)]
pub struct ViewResult {
    /// The photo.
    pub image: PathBuf,
    /// Whether the view took part in the final calibration.
    pub used: bool,
    /// RMS reprojection error of the view's corners at the final model, px; NaN for a rejected
    /// view (its RMS at the fit that rejected it is in `rejection`).
    pub rms_px: f64,
    /// Largest reprojection error of the view's corners at the final model, px; NaN for a
    /// rejected view.
    pub worst_px: f64,
    /// Why the view was rejected, if it was.
    pub rejection: Option<String>,
    /// Pose of the board in the camera frame (for used views).
    pub cam_from_board: Option<Isometry3<f64>>,
    /// The detected corners of a used view (px); empty for a rejected view.
    pub corners_px: Vec<Vector2<f64>>,
    /// Each corner's reprojection residual at the final model, projected minus detected (px,
    /// the order of `corners_px`; NaN where a corner does not project).
    pub residuals_px: Vec<Vector2<f64>>,
}

/// The calibrated camera and everything that tells how good it is.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The intrinsics and the covariance of `(fx, fy, cx, cy, dist…)` (always present).
    pub intrinsics: CalibratedCamera,
    /// RMS over all corners of the used views, px.
    pub rms_px: f64,
    /// OpenCV's own standard deviations, the layout of `Camera::params` (for comparison).
    pub std_opencv: Vec<f64>,
    /// Every detection's part, in the order of the detections given.
    pub views: Vec<ViewResult>,
    /// Corners of the used views (px), for the coverage of the uncertainty report.
    pub used_corners: Vec<Vector2<f64>>,
}

struct OpenCvFit {
    camera: Camera,
    poses: Vec<Isometry3<f64>>,
    std: Vec<f64>,
}

fn run_opencv(
    detections: &[&Detection],
    board: &BoardSpec,
    size: (u32, u32),
    options: &CalibrationOptions,
) -> Result<OpenCvFit, CameraError> {
    let mut object_points: Vector<Vector<Point3f>> = Vector::new();
    let mut image_points: Vector<Vector<Point2f>> = Vector::new();
    for detection in detections {
        object_points.push(
            detection
                .object_points(board)
                .iter()
                .map(|p| Point3f::new(p.x as f32, p.y as f32, p.z as f32))
                .collect(),
        );
        image_points.push(
            detection
                .corners
                .iter()
                .map(|c| Point2f::new(c.x as f32, c.y as f32))
                .collect(),
        );
    }
    let model = if options.rational {
        opencv::calib3d::CALIB_RATIONAL_MODEL
    } else {
        0
    };
    let image_size = Size::new(size.0 as i32, size.1 as i32);
    // Straight from OpenCV's start (distortion zero), and in two stages: the highest radial
    // terms held at zero first, then everything free from there. Both minimise the same
    // reprojection error; the lower one is kept (see the module documentation).
    let direct = opencv_calibration(&object_points, &image_points, image_size, None, model)?;
    let held = opencv::calib3d::CALIB_FIX_K3
        | if options.rational {
            opencv::calib3d::CALIB_FIX_K4
                | opencv::calib3d::CALIB_FIX_K5
                | opencv::calib3d::CALIB_FIX_K6
        } else {
            0
        };
    let first = opencv_calibration(
        &object_points,
        &image_points,
        image_size,
        None,
        model | held,
    )?;
    let staged = opencv_calibration(
        &object_points,
        &image_points,
        image_size,
        Some((&first.camera_matrix, &first.dist)),
        model | opencv::calib3d::CALIB_USE_INTRINSIC_GUESS,
    )?;
    let OpenCvCalibration {
        camera_matrix,
        dist,
        rvecs,
        tvecs,
        std_intrinsics,
        ..
    } = if staged.rms < direct.rms {
        staged
    } else {
        direct
    };
    let at = |m: &Mat, i: i32| -> Result<f64, CameraError> {
        m.at::<f64>(i)
            .copied()
            .map_err(opencv_error("reading the calibration"))
    };
    let k = |r: i32, c: i32| -> Result<f64, CameraError> {
        camera_matrix
            .at_2d::<f64>(r, c)
            .copied()
            .map_err(opencv_error("reading the camera matrix"))
    };
    let n_dist = if options.rational { 8 } else { 5 };
    let dist_values: Vec<f64> = (0..n_dist)
        .map(|i| at(&dist, i))
        .collect::<Result<_, _>>()?;
    let camera = Camera::new(
        size.0,
        size.1,
        k(0, 0)?,
        k(1, 1)?,
        k(0, 2)?,
        k(1, 2)?,
        &dist_values,
    )
    .map_err(|e| CameraError::Unusable(e.to_string()))?;
    let mut poses = Vec::with_capacity(detections.len());
    for (rvec, tvec) in rvecs.iter().zip(tvecs.iter()) {
        let omega = Vector3::new(at(&rvec, 0)?, at(&rvec, 1)?, at(&rvec, 2)?);
        let t = Vector3::new(at(&tvec, 0)?, at(&tvec, 1)?, at(&tvec, 2)?);
        poses.push(Isometry3::from_parts(
            Translation3::from(t),
            UnitQuaternion::from_scaled_axis(omega),
        ));
    }
    let std = (0..4 + n_dist)
        .map(|i| at(&std_intrinsics, i))
        .collect::<Result<_, _>>()?;
    Ok(OpenCvFit { camera, poses, std })
}

/// What one `calibrateCameraExtended` call gives.
struct OpenCvCalibration {
    rms: f64,
    camera_matrix: Mat,
    dist: Mat,
    rvecs: Vector<Mat>,
    tvecs: Vector<Mat>,
    std_intrinsics: Mat,
}

/// `calibrateCameraExtended` with `flags`, from `guess` (camera matrix, distortion) when given.
fn opencv_calibration(
    object_points: &Vector<Vector<Point3f>>,
    image_points: &Vector<Vector<Point2f>>,
    image_size: Size,
    guess: Option<(&Mat, &Mat)>,
    flags: i32,
) -> Result<OpenCvCalibration, CameraError> {
    let (mut camera_matrix, mut dist) = match guess {
        Some((k, d)) => (
            k.try_clone()
                .map_err(opencv_error("copying the camera matrix"))?,
            d.try_clone()
                .map_err(opencv_error("copying the distortion"))?,
        ),
        None => (Mat::default(), Mat::default()),
    };
    let mut rvecs: Vector<Mat> = Vector::new();
    let mut tvecs: Vector<Mat> = Vector::new();
    let mut std_intrinsics = Mat::default();
    let mut std_extrinsics = Mat::default();
    let mut per_view = Mat::default();
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        100,
        f64::EPSILON,
    )
    .map_err(opencv_error("TermCriteria"))?;
    let rms = opencv::calib3d::calibrate_camera_extended(
        object_points,
        image_points,
        image_size,
        &mut camera_matrix,
        &mut dist,
        &mut rvecs,
        &mut tvecs,
        &mut std_intrinsics,
        &mut std_extrinsics,
        &mut per_view,
        flags,
        criteria,
    )
    .map_err(opencv_error("calibrateCameraExtended"))?;
    Ok(OpenCvCalibration {
        rms,
        camera_matrix,
        dist,
        rvecs,
        tvecs,
        std_intrinsics,
    })
}

/// Reprojection residuals of one view (px): `(rms, worst)`.
fn view_errors(
    camera: &Camera,
    pose: &Isometry3<f64>,
    board: &[Point3<f64>],
    corners: &[Vector2<f64>],
) -> (f64, f64) {
    let mut sum = 0.0;
    let mut worst = 0.0f64;
    for (x, observed) in board.iter().zip(corners) {
        let d = camera
            .project(&(pose * x))
            .map_or(f64::INFINITY, |p| (p - observed).norm());
        sum += d * d;
        worst = worst.max(d);
    }
    ((sum / corners.len() as f64).sqrt(), worst)
}

/// Calibrates from the detections (all of one image size), rejecting bad views as the module
/// documentation says.
pub fn calibrate(
    detections: &[Detection],
    board: &BoardSpec,
    options: &CalibrationOptions,
) -> Result<Calibration, CameraError> {
    let Some(first) = detections.first() else {
        return Err(CameraError::Unusable("no views".to_string()));
    };
    if let Some(other) = detections.iter().find(|d| d.size != first.size) {
        return Err(CameraError::MixedSizes {
            first: first.image.display().to_string(),
            first_size: first.size,
            other: other.image.display().to_string(),
            other_size: other.size,
        });
    }
    let objects: Vec<Vec<Point3<f64>>> =
        detections.iter().map(|d| d.object_points(board)).collect();
    let mut rejections: Vec<Option<String>> = vec![None; detections.len()];
    let (fit, used) = loop {
        let used: Vec<usize> = (0..detections.len())
            .filter(|&i| rejections[i].is_none())
            .collect();
        let views: Vec<&Detection> = used.iter().map(|&i| &detections[i]).collect();
        let fit = run_opencv(&views, board, first.size, options)?;
        let errors: Vec<(f64, f64)> = used
            .iter()
            .zip(&fit.poses)
            .map(|(&i, pose)| view_errors(&fit.camera, pose, &objects[i], &detections[i].corners))
            .collect();
        let mut sorted: Vec<f64> = errors.iter().map(|e| e.0).collect();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        let threshold = (options.outlier_factor * median).max(options.outlier_floor_px);
        let worst = (0..errors.len()).max_by(|&a, &b| errors[a].0.total_cmp(&errors[b].0));
        match worst {
            Some(w) if errors[w].0 > threshold && used.len() > options.min_views => {
                rejections[used[w]] = Some(format!(
                    "reprojection RMS {:.3} px is over {:.1}× the median view ({:.3} px) and {:.2} px",
                    errors[w].0, options.outlier_factor, median, options.outlier_floor_px
                ));
            }
            _ => break (fit, used),
        }
    };

    // Per-view results; rejected views are reported with the error of their last fit.
    let mut views: Vec<ViewResult> = detections
        .iter()
        .enumerate()
        .map(|(i, d)| ViewResult {
            image: d.image.clone(),
            used: false,
            rms_px: f64::NAN,
            worst_px: f64::NAN,
            rejection: rejections[i].clone(),
            cam_from_board: None,
            corners_px: Vec::new(),
            residuals_px: Vec::new(),
        })
        .collect();
    let mut sum_sq = 0.0;
    let mut count = 0usize;
    let mut used_corners = Vec::new();
    for (k, &i) in used.iter().enumerate() {
        let (rms, worst) = view_errors(
            &fit.camera,
            &fit.poses[k],
            &objects[i],
            &detections[i].corners,
        );
        sum_sq += rms * rms * detections[i].corners.len() as f64;
        count += detections[i].corners.len();
        used_corners.extend_from_slice(&detections[i].corners);
        views[i].used = true;
        views[i].rms_px = rms;
        views[i].worst_px = worst;
        views[i].cam_from_board = Some(fit.poses[k]);
        views[i].corners_px = detections[i].corners.clone();
        views[i].residuals_px = objects[i]
            .iter()
            .zip(&detections[i].corners)
            .map(|(x, observed)| {
                fit.camera
                    .project(&(fit.poses[k] * x))
                    .map_or(Vector2::repeat(f64::NAN), |p| p - observed)
            })
            .collect();
    }
    let rms_px = (sum_sq / count as f64).sqrt();
    let used_views: Vec<View> = used
        .iter()
        .map(|&i| (objects[i].as_slice(), detections[i].corners.as_slice()))
        .collect();
    let covariance = intrinsics_covariance(&fit.camera, &fit.poses, &used_views)
        .ok_or_else(|| {
            CameraError::Unusable(
                "the information matrix is singular: the views do not determine the intrinsics (tilt the board, fill the image)".to_string(),
            )
        })?;
    Ok(Calibration {
        intrinsics: CalibratedCamera {
            camera: fit.camera,
            covariance: Some(covariance),
        },
        rms_px,
        std_opencv: fit.std,
        views,
        used_corners,
    })
}

/// One view's corners: board-frame positions (m) and where they were found (px).
type View<'a> = (&'a [Point3<f64>], &'a [Vector2<f64>]);

/// The intrinsics block of `σ² (JᵀJ)⁻¹` (see the module documentation).
fn intrinsics_covariance(
    camera: &Camera,
    poses: &[Isometry3<f64>],
    views: &[View],
) -> Option<DMatrix<f64>> {
    let n = camera.params().len();
    let unknowns = n + 6 * poses.len();
    let mut jtj = DMatrix::<f64>::zeros(unknowns, unknowns);
    let mut sum_sq = 0.0;
    let mut residuals = 0usize;
    for (v, (pose, (object, corners))) in poses.iter().zip(views).enumerate() {
        for (x, observed) in object.iter().zip(corners.iter()) {
            let p = pose * x;
            let (pixel, j_point, j_params) = camera.project_with_jacobians(&p)?;
            let r = pixel - observed;
            sum_sq += r.norm_squared();
            residuals += 2;
            let rotated = pose.rotation * x.coords;
            let j_rotation = j_point * (-rotated.cross_matrix());
            // The row block of this corner: intrinsics, then the view's 6 pose columns.
            let mut row = DMatrix::<f64>::zeros(2, unknowns);
            row.view_mut((0, 0), (2, n)).copy_from(&j_params);
            row.view_mut((0, n + 6 * v), (2, 3)).copy_from(&j_rotation);
            row.view_mut((0, n + 6 * v + 3), (2, 3)).copy_from(&j_point);
            jtj += row.transpose() * &row;
        }
    }
    if residuals <= unknowns {
        return None;
    }
    let sigma2 = sum_sq / (residuals - unknowns) as f64;
    let inverse = jtj.cholesky()?.inverse();
    Some(inverse.view((0, 0), (n, n)).into_owned() * sigma2)
}
