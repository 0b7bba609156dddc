//! Camera intrinsics from a folder of board photos (chessboards or ChArUco boards).
//!
//! The only crate that sees OpenCV types: it wraps OpenCV's chessboard detectors, its aruco
//! module (ChArUco boards), `cornerSubPix` and `calibrateCameraExtended`, and hands back
//! nalgebra types and a [`legcal_lens::Camera`].
//!
//! - [`detect`]: board corners in each photo (in parallel), with a sub-pixel window sized to the
//!   corner spacing of that photo.
//! - [`charuco`]: a ChArUco board's corners, those in view, from its markers; the board's image
//!   as OpenCV draws it (for a renderer).
//! - [`calibrate`](mod@calibrate): OpenCV's calibration, automatic rejection of bad views,
//!   per-view residuals, and the full covariance of the intrinsics (from our own Jacobians at
//!   OpenCV's solution).
//! - [`cross_validate`](mod@cross_validate): the intrinsics calibrated on two halves of the
//!   views, to compare (mrcal's cross-validation).
//! - [`pose`]: a board's pose from its corners and a calibrated camera (`solvePnP`).
//! - [`run`](mod@run): the whole stage on a folder of photos.

#![warn(missing_docs)]

pub mod calibrate;
pub mod charuco;
pub mod cross_validate;
pub mod detect;
pub mod pose;
pub mod run;

use std::path::{Path, PathBuf};

pub use calibrate::{calibrate, Calibration, CalibrationOptions, ViewResult};
pub use cross_validate::{cross_validate, CrossValidation};
pub use detect::{
    detect_all, detect_in_region, detect_one, BoardSpec, Charuco, Detection, DetectionOutcome,
    Region,
};
pub use pose::{board_pose, BoardPose};
pub use run::{run, CameraRun, UncertaintySummary};

/// Extensions of the photos read from a folder (case ignored).
pub const IMAGE_EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "pgm", "tif", "tiff", "bmp"];

/// Why the camera cannot be calibrated.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// The photo folder does not exist (or is not a folder).
    #[error("{path}: no such folder; expected a folder of checkerboard photos (*.png, *.jpg)")]
    NoFolder {
        /// The folder given.
        path: PathBuf,
    },
    /// The photo folder cannot be listed.
    #[error("cannot list {path}: {source}")]
    List {
        /// The folder.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The folder holds no file with an image extension ([`IMAGE_EXTENSIONS`]).
    #[error("{path} holds 0 images; expected checkerboard photos (*.png, *.jpg, *.pgm, *.tif)")]
    NoImages {
        /// The folder.
        path: PathBuf,
    },
    /// The board was found in too few photos to calibrate.
    #[error(
        "the {board} was found in {found} photo(s) of {path}, at least {needed} are needed{hint}"
    )]
    TooFewViews {
        /// The folder.
        path: PathBuf,
        /// The board looked for, in words: `9×6 board` (inner corners) for a chessboard,
        /// `12×9-square ChArUco board` for a ChArUco board (boxed: the error stays small).
        board: Box<str>,
        /// Photos in which it was found.
        found: usize,
        /// Photos needed ([`run::MIN_VIEWS`]).
        needed: usize,
        /// Empty, or `"; <photo> shows a board of …"` when a nearby board size is found in a
        /// photo where the given one is not.
        hint: Box<str>,
    },
    /// The photos do not all have one size.
    #[error("photos of different sizes in one calibration: {first} is {first_size:?}, {other} is {other_size:?}")]
    MixedSizes {
        /// The first photo.
        first: String,
        /// Its `(width, height)`, px.
        first_size: (u32, u32),
        /// A photo of another size.
        other: String,
        /// Its `(width, height)`, px.
        other_size: (u32, u32),
    },
    /// An OpenCV call failed.
    #[error("OpenCV failed in {what}: {message}")]
    OpenCv {
        /// Which call, or what was being done.
        what: &'static str,
        /// OpenCV's message.
        message: String,
    },
    /// The calibration or pose ran but its result cannot be used (the reason given).
    #[error("the calibration result is unusable: {0}")]
    Unusable(String),
}

pub(crate) fn opencv_error(what: &'static str) -> impl Fn(opencv::Error) -> CameraError {
    move |e| CameraError::OpenCv {
        what,
        message: e.message,
    }
}

/// The photos of a folder (files with an extension of [`IMAGE_EXTENSIONS`]), sorted by name;
/// the other files are returned apart so the caller can say what it skipped. An error when the
/// folder holds no photo.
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
