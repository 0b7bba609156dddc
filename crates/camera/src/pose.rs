//! A board's pose in the camera frame from its detected corners and a calibrated camera
//! (OpenCV's iterative `solvePnP`: DLT/homography start, then Levenberg–Marquardt on the
//! reprojection error with the camera's distortion), with the reprojection RMS.

use legcal_lens::Camera;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use opencv::core::{Mat, MatTraitConst, Point2f, Point3f, Vector};

use crate::detect::{BoardSpec, Detection};
use crate::{opencv_error, CameraError};

/// A board pose and how well it reprojects.
#[derive(Clone, Debug)]
pub struct BoardPose {
    /// Board frame (`DATASET.md`) → camera frame.
    pub cam_from_board: Isometry3<f64>,
    pub rms_px: f64,
}

/// The pose of `board` seen as `detection` by `camera`.
pub fn board_pose(
    detection: &Detection,
    board: &BoardSpec,
    camera: &Camera,
) -> Result<BoardPose, CameraError> {
    let object = board.object_points();
    if object.len() != detection.corners.len() {
        return Err(CameraError::Unusable(format!(
            "{}: {} corners detected, the board has {}",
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
    let mut sum = 0.0;
    for (x, observed) in object.iter().zip(&detection.corners) {
        let d = camera
            .project(&(cam_from_board * x))
            .map_or(f64::INFINITY, |p| (p - observed).norm());
        sum += d * d;
    }
    Ok(BoardPose {
        cam_from_board,
        rms_px: (sum / object.len() as f64).sqrt(),
    })
}
