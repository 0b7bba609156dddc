//! The calibration as an OpenCV FileStorage YAML (the keys of OpenCV's calibration sample:
//! `image_width`, `image_height`, `camera_matrix`, `distortion_coefficients`,
//! `avg_reprojection_error`, `nframes`), so that OpenCV programs read it with `FileStorage`.

use std::path::Path;

use opencv::core::{FileStorage, FileStorageTrait, FileStorage_Mode, Mat};
use opencv::prelude::*;

use crate::{Calibration, CameraError};

/// Writes `path` (its folder must exist; the caller checks for overwriting): `nframes` counts
/// the views used, `avg_reprojection_error` is [`Calibration::rms_px`].
pub fn write_opencv_yaml(path: &Path, calibration: &Calibration) -> Result<(), CameraError> {
    let write_error = |e: opencv::Error| CameraError::Write {
        path: path.to_path_buf(),
        message: e.message,
    };
    let camera = &calibration.intrinsics.camera;
    let mut fs = FileStorage::new(path, FileStorage_Mode::WRITE as i32, "").map_err(write_error)?;
    if !fs.is_opened().map_err(write_error)? {
        return Err(CameraError::Write {
            path: path.to_path_buf(),
            message: "OpenCV could not open it for writing".to_string(),
        });
    }
    let k = Mat::from_slice_2d(&[
        [camera.fx, 0.0, camera.cx],
        [0.0, camera.fy, camera.cy],
        [0.0, 0.0, 1.0],
    ])
    .map_err(write_error)?;
    let dist = Mat::from_slice(camera.dist())
        .and_then(|m| {
            m.reshape(1, camera.dist().len() as i32)
                .and_then(|m| m.try_clone())
        })
        .map_err(write_error)?;
    fs.write_i32("image_width", camera.width as i32)
        .map_err(write_error)?;
    fs.write_i32("image_height", camera.height as i32)
        .map_err(write_error)?;
    fs.write_mat("camera_matrix", &k).map_err(write_error)?;
    fs.write_mat("distortion_coefficients", &dist)
        .map_err(write_error)?;
    fs.write_f64("avg_reprojection_error", calibration.rms_px)
        .map_err(write_error)?;
    fs.write_i32(
        "nframes",
        calibration.views.iter().filter(|v| v.used).count() as i32,
    )
    .map_err(write_error)?;
    fs.release().map_err(write_error)?;
    Ok(())
}
