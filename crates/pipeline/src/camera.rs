//! The camera stage: intrinsics from the board photos (OpenCV, through `legcal-camera`), or an
//! earlier calibration read from `camera.json`; either way one [`CalibratedCamera`] for the
//! stages after it, and the file record for `camera.json`.

use std::path::Path;

use legcal_camera::{BoardSpec, CalibrationOptions, CameraRun};
use legcal_dataset::camera_file::{BoardRecord, ProjectionUncertainty, SkippedRecord, ViewRecord};
use legcal_dataset::config::BoardConfig;
use legcal_dataset::{CameraFile, ToolStamp};
use legcal_lens::CalibratedCamera;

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
    /// The calibration, when it was made here (for the OpenCV YAML beside `camera.json`).
    pub calibration: Option<legcal_camera::Calibration>,
}

impl CameraStage {
    /// The board photos that could not be used, as warnings.
    pub fn warnings(&self) -> Vec<String> {
        self.file
            .skipped
            .iter()
            .map(|s| format!("{}: {}", s.image, s.reason))
            .collect()
    }

    /// The quality gate of the board calibration, as a sentence, when it failed.
    pub fn failed_gate(&self) -> Option<String> {
        (self.file.rms_px > RMS_GATE_PX).then(|| {
            format!(
                "camera: RMS reprojection error {:.3} px is over {} px",
                self.file.rms_px, RMS_GATE_PX
            )
        })
    }

    /// A warning when fewer than [`FEW_VIEWS`] views were used.
    pub fn few_views(&self) -> Option<String> {
        let used = self.file.views.iter().filter(|v| v.used).count();
        (used < FEW_VIEWS).then(|| {
            format!("only {used} views used; 20–30 photos filling the image at varied tilts give focal errors of about 0.05 %")
        })
    }
}

/// The detector's board for an i4.toml board (`[calibration_board]`, `[plate_board]`).
pub fn board_spec(board: &BoardConfig) -> BoardSpec {
    BoardSpec {
        cols: board.inner_corners[0],
        rows: board.inner_corners[1],
        square: board.square,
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

/// An earlier calibration.
pub fn load(path: &Path) -> Result<CameraStage, PipelineError> {
    let file = CameraFile::load(path)?;
    let intrinsics = file.intrinsics().map_err(PipelineError::UnusableCamera)?;
    Ok(CameraStage {
        intrinsics,
        file,
        calibration: None,
    })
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
    let file = camera_file(&result, board, folder);
    Ok(CameraStage {
        intrinsics: result.calibration.intrinsics.clone(),
        file,
        calibration: Some(result.calibration),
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
        ..CameraFile::of_intrinsics(&calibration.intrinsics, calibration.rms_px)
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
    text.push_str(&format!("RMS reprojection error {:.3} px", file.rms_px));
    if let Some((w, image)) = worst {
        text.push_str(&format!(", worst corner {w:.3} px ({image})"));
    }
    text.push('\n');
    let s = &file.std;
    text.push_str(&format!(
        "fx {:10.3} ± {:.3}   fy {:10.3} ± {:.3}\ncx {:10.3} ± {:.3}   cy {:10.3} ± {:.3}  (px)\n",
        file.fx, s.fx, file.fy, s.fy, file.cx, s.cx, file.cy, s.cy
    ));
    let dist: Vec<String> = file
        .dist
        .iter()
        .zip(&s.dist)
        .zip(legcal_lens::PARAM_NAMES[4..].iter())
        .map(|((d, sd), name)| format!("{name} {d:.5} ± {sd:.5}"))
        .collect();
    text.push_str(&format!("{}\n", dist.join(", ")));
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
        ("RMS reprojection".into(), format!("{:.3} px", file.rms_px)),
        (
            "fx, fy".into(),
            format!(
                "{:.3} ± {:.3}, {:.3} ± {:.3} px",
                file.fx, file.std.fx, file.fy, file.std.fy
            ),
        ),
        (
            "cx, cy".into(),
            format!(
                "{:.3} ± {:.3}, {:.3} ± {:.3} px",
                file.cx, file.std.cx, file.cy, file.std.cy
            ),
        ),
        ("dist".into(), format!("{:.5?}", file.dist)),
    ]
}
