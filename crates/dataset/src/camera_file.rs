//! `camera.json`: the calibrated intrinsics, their uncertainty, and the per-view diagnostics.
//!
//! Required keys (`docs/dataset.md`): `width`, `height`, `fx`, `fy`, `cx`, `cy`, `dist` (OpenCV
//! order). legcal adds `rms_px`, the standard deviation of each intrinsic (`std`), the full
//! covariance over `(fx, fy, cx, cy, dist…)`, the projection uncertainty, the board, the views
//! (worst first) and the files skipped; files from other tools need only the required keys. A
//! file without `std` and `covariance` gives intrinsics taken as exact (no covariance).

use std::path::Path;

use legcal_lens::{CalibratedCamera, Camera, LensError};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::{read_text, DatasetError, ToolStamp};

/// Standard deviations of the intrinsics (px, and unitless for `dist`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IntrinsicsStd {
    /// Of `fx`, px.
    pub fx: f64,
    /// Of `fy`, px.
    pub fy: f64,
    /// Of `cx`, px.
    pub cx: f64,
    /// Of `cy`, px.
    pub cy: f64,
    /// Of each distortion coefficient, in the order of `dist` (unitless).
    pub dist: Vec<f64>,
}

/// The projection uncertainty (px) from the covariance (`docs/math/camera.md`): at a pixel,
/// `√λmax` of the covariance of the projection after the best aligning rotation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProjectionUncertainty {
    /// Expected RMS difference to the true model over the area the boards covered.
    pub expected_rms_px: f64,
    /// At the image centre, px.
    pub centre_px: f64,
    /// The largest of the four edge midpoints', px.
    pub edges_px: f64,
    /// The largest of the four image corners', px (NaN, `null` in the file, where no corner
    /// unprojects).
    #[serde(deserialize_with = "crate::axes::lenient_number")]
    pub corners_px: f64,
    /// Fraction of the image (in 32-px cells) that holds a corner of a used view.
    pub covered_fraction: f64,
}

/// The intrinsics calibrated on two halves of the used views (alternate photos) and compared
/// across the image after the best aligning rotation, as mrcal cross-validates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CrossValidationRecord {
    /// Views in each half.
    pub views: [usize; 2],
    /// RMS over the covered area of the two models' projection difference, px.
    pub rms_px: f64,
    /// Its largest over the covered area, px.
    pub worst_px: f64,
    /// The RMS difference the two halves' own covariances predict over that area, px.
    pub predicted_rms_px: f64,
}

/// One photo's part in the calibration (a photo where the board was found).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewRecord {
    /// The photo (legcal writes its path from the photo folder's parent, e.g.
    /// `camera/0001.png`).
    pub image: String,
    /// Whether the view took part in the final calibration.
    pub used: bool,
    /// RMS reprojection error of its corners at the final model, px; absent for a rejected view.
    #[serde(default)]
    pub rms_px: Option<f64>,
    /// Largest reprojection error of its corners at the final model, px; absent for a rejected
    /// view.
    #[serde(default)]
    pub worst_px: Option<f64>,
    /// Why the view was rejected (with its RMS at the fit that rejected it), if it was.
    #[serde(default)]
    pub rejection: Option<String>,
}

/// A file not used, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SkippedRecord {
    /// The file.
    pub image: String,
    /// Why it was not used (not an image, unreadable, no board found).
    pub reason: String,
}

/// The calibration board.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoardRecord {
    /// Inner corners `[columns, rows]` (a ChArUco board's: one less than its squares).
    pub inner_corners: [u32; 2],
    /// Side of one square, m.
    pub square: f64,
    /// A ChArUco board's squares, marker and dictionary; absent for a chessboard.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub charuco: Option<crate::config::CharucoConfig>,
}

/// The content of `camera.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraFile {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Focal length along x, px.
    pub fx: f64,
    /// Focal length along y, px.
    pub fy: f64,
    /// Principal point x, px (pixel `(0, 0)` is the centre of the top-left pixel).
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Distortion coefficients, OpenCV order `k1 k2 p1 p2 [k3 [k4 k5 k6]]` (4, 5 or 8).
    pub dist: Vec<f64>,
    /// RMS reprojection error over the corners of the used views, px (absent in a file that
    /// does not say, e.g. one converted from another tool's format).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rms_px: Option<f64>,
    /// Standard deviation of each intrinsic; absent when the intrinsics are taken as exact.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std: Option<IntrinsicsStd>,
    /// Full covariance over `fx fy cx cy dist…`, row by row (px² in the `fx fy cx cy` block, px
    /// in its cross terms with the distortion, unitless in the distortion block).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance: Option<Vec<Vec<f64>>>,
    /// The projection uncertainty this covariance implies.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub projection_uncertainty: Option<ProjectionUncertainty>,
    /// The cross-validation of the intrinsics, when the calibration was made with enough views.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cross_validation: Option<CrossValidationRecord>,
    /// The board the photos showed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub board: Option<BoardRecord>,
    /// Every photo where the board was found: rejected first, then the used ones worst first.
    #[serde(default)]
    pub views: Vec<ViewRecord>,
    /// Files not used, and why.
    #[serde(default)]
    pub skipped: Vec<SkippedRecord>,
    /// Which program wrote the file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool: Option<ToolStamp>,
}

impl CameraFile {
    /// Reads `camera.json` and checks that its intrinsics make a camera (`fx`, `fy` positive,
    /// the rest finite, 4, 5 or 8 coefficients, a covariance of the right shape).
    pub fn load(path: &Path) -> Result<CameraFile, DatasetError> {
        let text = read_text(path)?;
        let file: CameraFile = serde_json::from_str(&text).map_err(|e| DatasetError::Syntax {
            path: path.to_path_buf(),
            message: crate::json_error(&text, &e),
        })?;
        if !(1..=100_000).contains(&file.width) || !(1..=100_000).contains(&file.height) {
            return Err(DatasetError::Invalid {
                path: path.to_path_buf(),
                message: format!(
                    "width × height = {} × {} px: an image has 1 to 100000 pixels each way",
                    file.width, file.height
                ),
            });
        }
        file.intrinsics().map_err(|e| DatasetError::Invalid {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(file)
    }

    /// The camera of these intrinsics with their covariance: the file's full covariance, or
    /// the standard deviations' squares on the diagonal when it has none (a file from another
    /// tool), or none (the intrinsics taken as exact) when it has neither.
    pub fn intrinsics(&self) -> Result<CalibratedCamera, LensError> {
        let camera = Camera::new(
            self.width,
            self.height,
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            &self.dist,
        )?;
        let n = camera.params().len();
        let covariance = match &self.covariance {
            Some(rows) if rows.len() == n && rows.iter().all(|r| r.len() == n) => {
                Some(DMatrix::from_fn(n, n, |r, c| rows[r][c]))
            }
            Some(rows) => {
                return Err(LensError::CovarianceShape {
                    rows: rows.len(),
                    cols: rows.iter().map(Vec::len).max().unwrap_or(0),
                    params: n,
                })
            }
            None => match &self.std {
                Some(s) => {
                    let mut std = vec![s.fx, s.fy, s.cx, s.cy];
                    std.extend(s.dist.iter().copied());
                    std.resize(n, 0.0);
                    Some(DMatrix::from_diagonal(&DVector::from_iterator(
                        n,
                        std.iter().map(|s| s * s),
                    )))
                }
                None => None,
            },
        };
        CalibratedCamera::new(camera, covariance)
    }

    /// The file's record of a calibrated camera: intrinsics, the standard deviations and the
    /// full covariance (neither for a camera taken as exact); the diagnostics (`rms_px`, views,
    /// board, …) are the caller's to fill.
    pub fn of_intrinsics(intrinsics: &CalibratedCamera, rms_px: Option<f64>) -> CameraFile {
        let camera = &intrinsics.camera;
        let std = intrinsics.std();
        CameraFile {
            width: camera.width,
            height: camera.height,
            fx: camera.fx,
            fy: camera.fy,
            cx: camera.cx,
            cy: camera.cy,
            dist: camera.dist().to_vec(),
            rms_px,
            std: intrinsics.covariance.as_ref().map(|_| IntrinsicsStd {
                fx: std[0],
                fy: std[1],
                cx: std[2],
                cy: std[3],
                dist: std[4..].to_vec(),
            }),
            covariance: intrinsics.covariance.as_ref().map(|c| {
                (0..c.nrows())
                    .map(|r| (0..c.ncols()).map(|k| c[(r, k)]).collect())
                    .collect()
            }),
            projection_uncertainty: None,
            cross_validation: None,
            board: None,
            views: Vec::new(),
            skipped: Vec::new(),
            tool: None,
        }
    }

    /// The file's JSON text, pretty-printed.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera whose image corners do not unproject has NaN corner uncertainty, written null.
    #[test]
    fn a_null_corner_uncertainty_loads_and_a_zero_width_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("camera.json");
        std::fs::write(
            &path,
            r#"{"width": 1024, "height": 768, "fx": 780.0, "fy": 780.0, "cx": 515.3, "cy": 380.2,
                "dist": [-0.3, 0.1, 0.0005, -0.0003, -0.015], "rms_px": 0.03,
                "std": {"fx": 0.1, "fy": 0.1, "cx": 0.1, "cy": 0.1, "dist": [0, 0, 0, 0, 0]},
                "projection_uncertainty": {"expected_rms_px": 0.01, "centre_px": 0.01,
                  "edges_px": 0.02, "corners_px": null, "covered_fraction": 0.5}}"#,
        )
        .unwrap();
        let file = CameraFile::load(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("\"width\": 1024", "\"width\": 0")).unwrap();
        let message = CameraFile::load(&path).unwrap_err().to_string();
        assert!(
            message.contains("camera.json") && message.contains("width × height = 0 × 768"),
            "{message}"
        );
        std::fs::write(&path, text.replace("\"fx\": 780.0", "\"fx\": NaN")).unwrap();
        let message = CameraFile::load(&path).unwrap_err().to_string();
        assert!(
            message.contains("NaN and Infinity are not JSON numbers"),
            "{message}"
        );
        let corners = file.projection_uncertainty.unwrap().corners_px;
        assert!(corners.is_nan(), "{corners}");
    }

    #[test]
    fn a_charuco_board_record_keeps_its_markers_and_a_chessboards_has_none() {
        use crate::config::{ArucoDictionary, CharucoConfig};
        let chessboard = BoardRecord {
            inner_corners: [9, 6],
            square: 0.025,
            charuco: None,
        };
        let text = serde_json::to_string(&chessboard).unwrap();
        assert!(!text.contains("charuco"), "{text}");
        let charuco = BoardRecord {
            inner_corners: [11, 8],
            square: 0.03,
            charuco: Some(CharucoConfig {
                squares: [12, 9],
                marker: 0.021,
                dictionary: ArucoDictionary::DICT_4X4_100,
            }),
        };
        let text = serde_json::to_string(&charuco).unwrap();
        assert!(text.contains("\"DICT_4X4_100\""), "{text}");
        let back: BoardRecord = serde_json::from_str(&text).unwrap();
        assert_eq!(back, charuco);
    }
}
