//! Camera intrinsics from a folder of checkerboard photos.
//!
//! The only crate that sees OpenCV types: it wraps OpenCV's chessboard detectors, `cornerSubPix`
//! and `calibrateCameraExtended`, and hands back nalgebra types and a [`legcal_lens::Camera`].
//!
//! - [`detect`]: board corners in each photo (in parallel), with a sub-pixel window sized to the
//!   corner spacing of that photo.
//! - [`calibrate`]: OpenCV's calibration, automatic rejection of bad views, per-view residuals,
//!   and the full covariance of the intrinsics (from our own Jacobians at OpenCV's solution).
//! - [`pose`]: a board's pose from its corners and a calibrated camera (`solvePnP`).
//! - [`yaml`]: an OpenCV FileStorage YAML that OpenCV programs read.

pub mod calibrate;
pub mod detect;
pub mod pose;
pub mod run;
pub mod yaml;

use std::path::{Path, PathBuf};

pub use calibrate::{calibrate, Calibration, CalibrationOptions, ViewResult};
pub use detect::{detect_all, detect_one, BoardSpec, Detection, DetectionOutcome};
pub use pose::{board_pose, BoardPose};
pub use run::{run, CameraRun, UncertaintySummary};

/// Extensions of the photos read from a folder (case ignored).
pub const IMAGE_EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "pgm", "tif", "tiff", "bmp"];

/// Why the camera cannot be calibrated.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("{path}: no such folder; expected a folder of checkerboard photos (*.png, *.jpg)")]
    NoFolder { path: PathBuf },
    #[error("cannot list {path}: {source}")]
    List {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} holds 0 images; expected checkerboard photos (*.png, *.jpg, *.pgm, *.tif)")]
    NoImages { path: PathBuf },
    #[error("the {cols}×{rows} board was found in {found} photo(s) of {path}, at least {needed} are needed{hint}")]
    TooFewViews {
        path: PathBuf,
        cols: u32,
        rows: u32,
        found: usize,
        needed: usize,
        hint: String,
    },
    #[error("photos of different sizes in one calibration: {first} is {first_size:?}, {other} is {other_size:?}")]
    MixedSizes {
        first: String,
        first_size: (u32, u32),
        other: String,
        other_size: (u32, u32),
    },
    #[error("OpenCV failed in {what}: {message}")]
    OpenCv { what: &'static str, message: String },
    #[error("the calibration result is unusable: {0}")]
    Unusable(String),
    #[error("cannot write {path}: {message}")]
    Write { path: PathBuf, message: String },
}

pub(crate) fn opencv_error(what: &'static str) -> impl Fn(opencv::Error) -> CameraError {
    move |e| CameraError::OpenCv {
        what,
        message: e.message,
    }
}

/// The photos of a folder, sorted by name; non-image files are returned apart so the caller can
/// say what it skipped.
pub fn list_images(folder: &Path) -> Result<(Vec<PathBuf>, Vec<PathBuf>), CameraError> {
    if !folder.is_dir() {
        return Err(CameraError::NoFolder {
            path: folder.to_path_buf(),
        });
    }
    let entries = std::fs::read_dir(folder).map_err(|source| CameraError::List {
        path: folder.to_path_buf(),
        source,
    })?;
    let mut images = Vec::new();
    let mut others = Vec::new();
    for entry in entries.flatten() {
        let path = entry.path();
        if !path.is_file() {
            continue;
        }
        let is_image = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()));
        if is_image {
            images.push(path);
        } else {
            others.push(path);
        }
    }
    images.sort();
    others.sort();
    if images.is_empty() {
        return Err(CameraError::NoImages {
            path: folder.to_path_buf(),
        });
    }
    Ok((images, others))
}
