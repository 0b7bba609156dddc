//! A board's pose in the camera frame from its detected corners and a calibrated camera
//! (OpenCV's iterative `solvePnP`: DLT/homography start, then Levenberg–Marquardt on the
//! reprojection error with the camera's distortion), with the reprojection RMS and the
//! covariance of the board origin: the translation block of `σ² (JᵀJ)⁻¹`, `J` the Jacobian of
//! the corner residuals with respect to a left rotation increment and the translation,
//! `σ² = Σr² / (2N − 6)`.

use legcal_lens::Camera;
use nalgebra::{DMatrix, Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use opencv::core::{Mat, MatTraitConst, Point2f, Point3f, Vector};

use crate::detect::{BoardSpec, Detection};
use crate::{opencv_error, CameraError};

/// Fewest corners a pose is solved from (four fix a plane's homography; two more leave the
/// covariance's `2N − 6` degrees of freedom).
pub const MIN_POSE_CORNERS: usize = 6;

/// A board pose and how well it reprojects.
#[derive(Clone, Debug)]
pub struct BoardPose {
    /// Board frame (`docs/dataset.md`) → camera frame.
    pub cam_from_board: Isometry3<f64>,
    /// RMS reprojection error over the board's corners, px.
    pub rms_px: f64,
    /// Covariance of the board origin in the camera frame (m²), from the corner residuals.
    pub origin_covariance: Matrix3<f64>,
}

/// Corner residuals (px, x then y per corner) of a board pose.
fn residuals(
    camera: &Camera,
    pose: &Isometry3<f64>,
    object: &[nalgebra::Point3<f64>],
    corners: &[nalgebra::Vector2<f64>],
) -> Option<Vec<f64>> {
    let mut r = Vec::with_capacity(2 * object.len());
    for (x, observed) in object.iter().zip(corners) {
        let p = camera.project(&(pose * x))?;
        r.push(p.x - observed.x);
        r.push(p.y - observed.y);
    }
    Some(r)
}

/// Covariance of the translation of `pose`, from numerical derivatives of the residuals.
fn origin_covariance(
    camera: &Camera,
    pose: &Isometry3<f64>,
    object: &[nalgebra::Point3<f64>],
    corners: &[nalgebra::Vector2<f64>],
) -> Option<Matrix3<f64>> {
    let r0 = residuals(camera, pose, object, corners)?;
    let m = r0.len();
    let mut j = DMatrix::zeros(m, 6);
    for k in 0..6 {
        let h = 1e-7;
        let perturbed = |sign: f64| {
            let mut d = [0.0; 6];
            d[k] = sign * h;
            let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2]));
            Isometry3::from_parts(
                Translation3::from(pose.translation.vector + Vector3::new(d[3], d[4], d[5])),
                rotation * pose.rotation,
            )
        };
        let plus = residuals(camera, &perturbed(1.0), object, corners)?;
        let minus = residuals(camera, &perturbed(-1.0), object, corners)?;
        for i in 0..m {
            j[(i, k)] = (plus[i] - minus[i]) / (2.0 * h);
        }
    }
    let sigma2 = r0.iter().map(|v| v * v).sum::<f64>() / (m as f64 - 6.0).max(1.0);
    let covariance = (j.transpose() * &j).try_inverse()? * sigma2;
    Some(covariance.fixed_view::<3, 3>(3, 3).into_owned())
}

/// The pose of `board` seen as `detection` by `camera`.
pub fn board_pose(
    detection: &Detection,
    board: &BoardSpec,
    camera: &Camera,
) -> Result<BoardPose, CameraError> {
    let object = detection.object_points(board);
    if object.len() != detection.corners.len() || object.len() < MIN_POSE_CORNERS {
        return Err(CameraError::Unusable(format!(
            "{}: {} corners detected ({} of them on the board), a pose needs at least {MIN_POSE_CORNERS}",
            detection.image.display(),
            detection.corners.len(),
            object.len()
        )));
    }
    let object_points: Vector<Point3f> = object
        .iter()
        .map(|p| Point3f::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let image_points: Vector<Point2f> = detection
        .corners
        .iter()
        .map(|c| Point2f::new(c.x as f32, c.y as f32))
        .collect();
    let k = [
        [camera.fx, 0.0, camera.cx],
        [0.0, camera.fy, camera.cy],
        [0.0, 0.0, 1.0],
    ];
    let camera_matrix = Mat::from_slice_2d(&k).map_err(opencv_error("camera matrix"))?;
    let dist = Mat::from_slice(camera.dist()).map_err(opencv_error("distortion"))?;
    let mut rvec = Mat::default();
    let mut tvec = Mat::default();
    let found = opencv::calib3d::solve_pnp(
        &object_points,
        &image_points,
        &camera_matrix,
        &dist,
        &mut rvec,
        &mut tvec,
        false,
        opencv::calib3d::SOLVEPNP_ITERATIVE,
    )
    .map_err(opencv_error("solvePnP"))?;
    if !found {
        return Err(CameraError::Unusable(format!(
            "{}: solvePnP found no board pose",
            detection.image.display()
        )));
    }
    let at = |m: &Mat, i: i32| -> Result<f64, CameraError> {
        m.at::<f64>(i)
            .copied()
            .map_err(opencv_error("reading the pose"))
    };
    let omega = Vector3::new(at(&rvec, 0)?, at(&rvec, 1)?, at(&rvec, 2)?);
    let t = Vector3::new(at(&tvec, 0)?, at(&tvec, 1)?, at(&tvec, 2)?);
    let cam_from_board = Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_scaled_axis(omega),
    );
    let unusable = || {
        CameraError::Unusable(format!(
            "{}: the board pose puts a corner outside the camera's model",
            detection.image.display()
        ))
    };
    let r = residuals(camera, &cam_from_board, &object, &detection.corners).ok_or_else(unusable)?;
    let origin_covariance = origin_covariance(camera, &cam_from_board, &object, &detection.corners)
        .ok_or_else(unusable)?;
    Ok(BoardPose {
        cam_from_board,
        rms_px: (r.iter().map(|v| v * v).sum::<f64>() / object.len() as f64).sqrt(),
        origin_covariance,
    })
}
