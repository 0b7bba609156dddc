//! The camera stage: intrinsics from the board photos (OpenCV, through `legcal-camera`), or an
//! earlier calibration read from a camera file (legcal's `camera.json`, or OpenCV's, ROS's,
//! Kalibr's or mrcal's: `legcal_dataset::camera_formats`); either way one [`CalibratedCamera`]
//! for the stages after it, and the file record for `camera.json`.

use std::path::{Path, PathBuf};

use legcal_camera::{BoardSpec, CalibrationOptions, CameraRun, Charuco};
use legcal_dataset::camera_file::{
    BoardRecord, CrossValidationRecord, ProjectionUncertainty, SkippedRecord, ViewRecord,
};
use legcal_dataset::camera_formats::{self, CameraFormat};
use legcal_dataset::config::{ArucoDictionary, BoardConfig, CharucoConfig};
use legcal_dataset::{CameraFile, ToolStamp};
use legcal_lens::CalibratedCamera;

use crate::camera_section::{summarise_cross_validation, CrossValidationSummary};
use crate::{Inputs, Observer, PipelineError};

/// RMS reprojection error above which the calibration is flagged (exit code 1), px.
pub const RMS_GATE_PX: f64 = 1.0;
/// Fewer used views than this earns a warning: 20–30 photos are needed for 0.05 % focal errors.
pub const FEW_VIEWS: usize = 10;

/// What the camera stage gives.
#[derive(Clone, Debug)]
pub struct CameraStage {
    /// The camera and its covariance, for every later stage.
    pub intrinsics: CalibratedCamera,
    /// The record of `camera.json` (read, or made from the calibration).
    pub file: CameraFile,
    /// The calibration, when it was made here.
    pub calibration: Option<legcal_camera::Calibration>,
    /// The file the camera was read from and its format, when it was not calibrated here.
    pub source: Option<(PathBuf, CameraFormat)>,
    /// The intrinsics of two halves of the board views compared, or why not.
    pub cross_validation: Result<CrossValidationSummary, String>,
}

impl CameraStage {
    /// The board photos that could not be used, and intrinsics taken as exact, as warnings.
    pub fn warnings(&self) -> Vec<String> {
        let mut warnings: Vec<String> = self
            .file
            .skipped
            .iter()
            .map(|s| format!("{}: {}", s.image, s.reason))
            .collect();
        if let Some(exact) = self.exact_intrinsics() {
            warnings.push(exact);
        }
        warnings
    }

    /// When the camera file gave no uncertainty, what that means, as a sentence.
    pub fn exact_intrinsics(&self) -> Option<String> {
        if self.intrinsics.covariance.is_some() {
            return None;
        }
        let file = self.source.as_ref().map_or_else(
            || "the camera".to_string(),
            |(path, format)| format!("{} ({})", path.display(), format.name()),
        );
        Some(format!(
            "{file} gives no std or covariance of the intrinsics: they are taken as exact, the refinement holds them (--intrinsics prior acts as fixed) and the parameters' std leave the camera's uncertainty out"
        ))
    }

    /// The quality gate of the board calibration, as a sentence, when it failed.
    pub fn failed_gate(&self) -> Option<String> {
        let rms = self.file.rms_px?;
        (rms > RMS_GATE_PX)
            .then(|| format!("camera: RMS reprojection error {rms:.3} px is over {RMS_GATE_PX} px"))
    }

    /// A warning when the board calibration made here used fewer than [`FEW_VIEWS`] views.
    pub fn few_views(&self) -> Option<String> {
        let used = self.file.views.iter().filter(|v| v.used).count();
        (self.calibration.is_some() && used < FEW_VIEWS).then(|| {
            format!("only {used} views used; 20–30 photos filling the image at varied tilts give focal errors of about 0.05 %")
        })
    }
}

/// The detector's board for an i4.toml board (`[calibration_board]`, `[plate_board]`).
pub fn board_spec(board: &BoardConfig) -> BoardSpec {
    let [cols, rows] = board.inner_corner_grid();
    BoardSpec {
        cols,
        rows,
        square: board.square,
        charuco: board.charuco().map(|c| Charuco {
            marker: c.marker,
            dictionary: c.dictionary.opencv_id(),
        }),
    }
}

/// i4.toml's `[calibration_board]`, or an error saying what to add.
pub fn calibration_board(inputs: &Inputs) -> Result<BoardSpec, PipelineError> {
    match &inputs.config.calibration_board {
        Some(board) => Ok(board_spec(board)),
        None => Err(PipelineError::Input(format!(
            "{}: no [calibration_board]: add it (inner_corners, square) to calibrate from {}/camera, or pass --camera camera.json",
            inputs.config_path().display(),
            inputs.dataset.display()
        ))),
    }
}

/// An earlier calibration, in any format `camera_formats` reads.
pub fn load(path: &Path) -> Result<CameraStage, PipelineError> {
    let (file, format) = camera_formats::load(path)?;
    let intrinsics = file.intrinsics().map_err(PipelineError::UnusableCamera)?;
    Ok(CameraStage {
        intrinsics,
        file,
        calibration: None,
        source: Some((path.to_path_buf(), format)),
        cross_validation: Err(
            "the camera was read from a file; a cross-validation needs the board photos"
                .to_string(),
        ),
    })
}

/// The camera files written beside `camera_json` (`camera.yml`, `camera-ros.yaml`,
/// `camera.cameramodel`) and their text, for `file`.
pub fn companion_files(camera_json: &Path, file: &CameraFile) -> Vec<(PathBuf, String)> {
    camera_formats::companions(camera_json)
        .into_iter()
        .filter_map(|(path, format)| camera_formats::to_text(format, file).map(|t| (path, t)))
        .collect()
}

/// Detects the boards in `folder` (progress to `observer`) and calibrates.
pub fn calibrate(
    folder: &Path,
    board: &BoardSpec,
    rational: bool,
    observer: &dyn Observer,
) -> Result<CameraStage, PipelineError> {
    let calibration_error = |error| PipelineError::Calibration {
        folder: folder.to_path_buf(),
        error,
    };
    let count = legcal_camera::list_images(folder)
        .map_err(calibration_error)?
        .0
        .len();
    observer.begin("detecting boards", count);
    let options = CalibrationOptions {
        rational,
        ..CalibrationOptions::default()
    };
    let result = legcal_camera::run(folder, board, &options, &|| observer.step());
    observer.end();
    let result = result.map_err(calibration_error)?;
    let cross_validation = result
        .cross_validation
        .as_ref()
        .map_err(Clone::clone)
        .and_then(|cv| summarise_cross_validation(cv, &result.uncertainty.grid));
    let file = CameraFile {
        cross_validation: cross_validation
            .as_ref()
            .ok()
            .map(|cv| CrossValidationRecord {
                views: cv.views,
                rms_px: cv.comparison.rms_px,
                worst_px: cv.comparison.worst_px,
                predicted_rms_px: cv.predicted_rms_px,
            }),
        ..camera_file(&result, board, folder)
    };
    Ok(CameraStage {
        intrinsics: result.calibration.intrinsics.clone(),
        file,
        calibration: Some(result.calibration),
        source: None,
        cross_validation,
    })
}

/// A path as shown in camera.json: relative to the folder's parent.
fn relative(path: &Path, folder: &Path) -> String {
    let shown = folder
        .parent()
        .and_then(|p| path.strip_prefix(p).ok())
        .unwrap_or(path);
    shown.display().to_string()
}

/// The record of `camera.json` for a calibration: views rejected first, then the used views
/// worst first (ties by file name).
fn camera_file(result: &CameraRun, board: &BoardSpec, folder: &Path) -> CameraFile {
    let calibration = &result.calibration;
    let mut views: Vec<ViewRecord> = calibration
        .views
        .iter()
        .map(|v| ViewRecord {
            image: relative(&v.image, folder),
            used: v.used,
            rms_px: v.rms_px.is_finite().then_some(v.rms_px),
            worst_px: v.worst_px.is_finite().then_some(v.worst_px),
            rejection: v.rejection.clone(),
        })
        .collect();
    views.sort_by(|a, b| {
        a.used
            .cmp(&b.used)
            .then(b.rms_px.unwrap_or(0.0).total_cmp(&a.rms_px.unwrap_or(0.0)))
            .then(a.image.cmp(&b.image))
    });
    let uncertainty = &result.uncertainty;
    CameraFile {
        projection_uncertainty: Some(ProjectionUncertainty {
            expected_rms_px: uncertainty.expected_rms_px,
            centre_px: uncertainty.centre_px,
            edges_px: uncertainty.edges_px,
            corners_px: uncertainty.corners_px,
            covered_fraction: uncertainty.covered_fraction,
        }),
        board: Some(BoardRecord {
            inner_corners: [board.cols, board.rows],
            square: board.square,
            charuco: board.charuco.and_then(|c| {
                Some(CharucoConfig {
                    squares: [board.cols + 1, board.rows + 1],
                    marker: c.marker,
                    dictionary: *ArucoDictionary::ALL.get(usize::try_from(c.dictionary).ok()?)?,
                })
            }),
        }),
        views,
        skipped: result
            .skipped
            .iter()
            .map(|(p, reason)| SkippedRecord {
                image: relative(p, folder),
                reason: reason.clone(),
            })
            .collect(),
        tool: Some(ToolStamp::of_this_process()),
        ..CameraFile::of_intrinsics(&calibration.intrinsics, Some(calibration.rms_px))
    }
}

/// What mrcal prints: RMS and worst residual, outliers and which, per-view residuals worst
/// first, standard deviations, projection uncertainty.
pub fn summary(file: &CameraFile) -> String {
    let used: Vec<&ViewRecord> = file.views.iter().filter(|v| v.used).collect();
    let worst = used
        .iter()
        .filter_map(|v| v.worst_px.map(|w| (w, v.image.as_str())))
        .max_by(|a, b| a.0.total_cmp(&b.0));
    let mut text = format!(
        "camera {}×{}, {} views used of {} with a board, {} files skipped\n",
        file.width,
        file.height,
        used.len(),
        file.views.len(),
        file.skipped.len()
    );
    match file.rms_px {
        Some(rms) => text.push_str(&format!("RMS reprojection error {rms:.3} px")),
        None => text.push_str("RMS reprojection error not given"),
    }
    if let Some((w, image)) = worst {
        text.push_str(&format!(", worst corner {w:.3} px ({image})"));
    }
    text.push('\n');
    let std = |i: usize| match &file.std {
        Some(s) => format!(" ± {:.3}", [s.fx, s.fy, s.cx, s.cy][i]),
        None => String::new(),
    };
    text.push_str(&format!(
        "fx {:10.3}{}   fy {:10.3}{}\ncx {:10.3}{}   cy {:10.3}{}  (px)\n",
        file.fx,
        std(0),
        file.fy,
        std(1),
        file.cx,
        std(2),
        file.cy,
        std(3)
    ));
    let dist: Vec<String> = file
        .dist
        .iter()
        .enumerate()
        .zip(legcal_lens::PARAM_NAMES[4..].iter())
        .map(
            |((i, d), name)| match file.std.as_ref().and_then(|s| s.dist.get(i)) {
                Some(sd) => format!("{name} {d:.5} ± {sd:.5}"),
                None => format!("{name} {d:.5}"),
            },
        )
        .collect();
    text.push_str(&format!("{}\n", dist.join(", ")));
    if file.std.is_none() && file.covariance.is_none() {
        text.push_str("no std in the file: the intrinsics are taken as exact\n");
    }
    if let Some(u) = &file.projection_uncertainty {
        text.push_str(&format!(
            "projection uncertainty: centre {:.3} px, edges {:.3} px, corners {:.3} px; expected RMS over the covered {:.0} % of the image {:.3} px\n",
            u.centre_px,
            u.edges_px,
            u.corners_px,
            100.0 * u.covered_fraction,
            u.expected_rms_px
        ));
    }
    if let Some(c) = &file.cross_validation {
        text.push_str(&format!(
            "cross-validation ({} + {} views): {}\n",
            c.views[0],
            c.views[1],
            legcal_report::camera::cross_validation_verdict(c.rms_px, c.predicted_rms_px)
        ));
    }
    text.push_str("views, worst first:\n");
    for view in &file.views {
        match (&view.rejection, view.rms_px) {
            (Some(reason), _) => {
                text.push_str(&format!("  {:<32} rejected: {reason}\n", view.image))
            }
            (None, Some(rms)) => text.push_str(&format!(
                "  {:<32} {rms:.3} px RMS, worst {:.3} px\n",
                view.image,
                view.worst_px.unwrap_or(f64::NAN)
            )),
            (None, None) => {}
        }
    }
    text
}

/// The report's camera table.
pub fn table(file: &CameraFile) -> Vec<(String, String)> {
    let used = file.views.iter().filter(|v| v.used).count();
    vec![
        ("image".into(), format!("{}×{} px", file.width, file.height)),
        (
            "views used".into(),
            format!("{used} of {}", file.views.len()),
        ),
        (
            "RMS reprojection".into(),
            file.rms_px
                .map_or_else(|| "not given".to_string(), |r| format!("{r:.3} px")),
        ),
        (
            "fx, fy".into(),
            match &file.std {
                Some(s) => format!(
                    "{:.3} ± {:.3}, {:.3} ± {:.3} px",
                    file.fx, s.fx, file.fy, s.fy
                ),
                None => format!("{:.3}, {:.3} px (taken as exact)", file.fx, file.fy),
            },
        ),
        (
            "cx, cy".into(),
            match &file.std {
                Some(s) => format!(
                    "{:.3} ± {:.3}, {:.3} ± {:.3} px",
                    file.cx, s.cx, file.cy, s.cy
                ),
                None => format!("{:.3}, {:.3} px (taken as exact)", file.cx, file.cy),
            },
        ),
        ("dist".into(), format!("{:.5?}", file.dist)),
    ]
}
