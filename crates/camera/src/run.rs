//! The whole camera stage on a folder: list, detect, calibrate, and summarise the uncertainty.

use std::path::{Path, PathBuf};

use legcal_lens::{covered_grid, projection_uncertainty};
use nalgebra::Vector2;

use crate::detect::suggest_board_sizes;
use crate::{
    calibrate, cross_validate, detect_all, list_images, BoardSpec, Calibration, CalibrationOptions,
    CameraError, CrossValidation, DetectionOutcome,
};

/// Side of the cells that define the covered area, px.
pub const COVERAGE_CELL_PX: f64 = 32.0;
/// Fewest views accepted for a calibration.
pub const MIN_VIEWS: usize = 3;

/// The projection uncertainty where a user looks for it (mrcal's report).
#[derive(Clone, Debug)]
pub struct UncertaintySummary {
    /// Expected RMS difference to the true model over the covered area, px.
    pub expected_rms_px: f64,
    /// At the image centre, px.
    pub centre_px: f64,
    /// Largest of the four edge midpoints, px.
    pub edges_px: f64,
    /// Largest of the four image corners that unproject, px (NaN when none does).
    pub corners_px: f64,
    /// The covered-area grid the rotation is fitted on.
    pub grid: Vec<Vector2<f64>>,
    /// Fraction of the image's [`COVERAGE_CELL_PX`] cells that hold a corner of a used view.
    pub covered_fraction: f64,
}

/// What the camera stage produced.
#[derive(Clone, Debug)]
pub struct CameraRun {
    /// The calibration.
    pub calibration: Calibration,
    /// Its projection uncertainty.
    pub uncertainty: UncertaintySummary,
    /// Files not used, with the reason (not an image, unreadable, board not found).
    pub skipped: Vec<(PathBuf, String)>,
    /// Files with an image extension in the folder.
    pub photos: usize,
    /// The intrinsics calibrated on two halves of the used views, or why not.
    pub cross_validation: Result<CrossValidation, String>,
}

/// Calibrates from the photos in `folder`; `progress` is called once per photo detected.
pub fn run(
    folder: &Path,
    board: &BoardSpec,
    options: &CalibrationOptions,
    progress: &(dyn Fn() + Sync),
) -> Result<CameraRun, CameraError> {
    let (images, others) = list_images(folder)?;
    let mut skipped: Vec<(PathBuf, String)> = others
        .into_iter()
        .map(|p| {
            (
                p,
                "not an image file (by its extension); ignored".to_string(),
            )
        })
        .collect();
    let outcomes = detect_all(&images, board, progress);
    let mut detections = Vec::new();
    for outcome in outcomes {
        match outcome {
            DetectionOutcome::Found(d) => detections.push(d),
            DetectionOutcome::NotFound { image, .. } => skipped.push((
                image,
                match board.charuco {
                    None => format!("no {}×{} board found", board.cols, board.rows),
                    Some(_) => format!(
                        "no {}×{}-square ChArUco board found (at least {} corners on two rows and two columns)",
                        board.cols + 1,
                        board.rows + 1,
                        crate::charuco::MIN_CORNERS
                    ),
                },
            )),
            DetectionOutcome::Unreadable { image, reason } => skipped.push((image, reason)),
        }
    }
    if detections.len() < MIN_VIEWS {
        let readable: Vec<&PathBuf> = skipped
            .iter()
            .filter(|(_, reason)| reason.starts_with("no "))
            .map(|(p, _)| p)
            .collect();
        let mut hint = String::new();
        // The nearby sizes are chessboards' (a ChArUco board's squares come from i4.toml).
        if detections.is_empty() && board.charuco.is_none() {
            if let Some(first) = readable.first() {
                let sizes = suggest_board_sizes(first, board);
                if !sizes.is_empty() {
                    hint = format!(
                        "; {} shows a board of {} inner corners: set [calibration_board] inner_corners (columns, rows of inner corners, not squares) or --board",
                        first.display(),
                        sizes
                            .iter()
                            .map(|(c, r)| format!("{c}x{r}"))
                            .collect::<Vec<_>>()
                            .join(" or ")
                    );
                }
            }
        }
        return Err(CameraError::TooFewViews {
            path: folder.to_path_buf(),
            board: match board.charuco {
                None => format!("{}×{} board", board.cols, board.rows),
                Some(_) => format!("{}×{}-square ChArUco board", board.cols + 1, board.rows + 1),
            }
            .into(),
            found: detections.len(),
            needed: MIN_VIEWS,
            hint: hint.into(),
        });
    }
    let options = CalibrationOptions {
        min_views: options.min_views.max(MIN_VIEWS),
        ..*options
    };
    let calibration = calibrate(&detections, board, &options)?;
    let cross_validation = cross_validate(&detections, &calibration, board, &options);
    let uncertainty = summarise_uncertainty(&calibration).ok_or_else(|| {
        CameraError::Unusable("the projection uncertainty cannot be computed".to_string())
    })?;
    Ok(CameraRun {
        photos: images.len(),
        calibration,
        uncertainty,
        skipped,
        cross_validation,
    })
}

/// Projection uncertainty at the centre, edges and corners, and over the covered area.
pub fn summarise_uncertainty(calibration: &Calibration) -> Option<UncertaintySummary> {
    let camera = &calibration.intrinsics.camera;
    let covariance = calibration.intrinsics.covariance.as_ref()?;
    let (w, h) = (camera.width as f64 - 1.0, camera.height as f64 - 1.0);
    let grid = covered_grid(
        &calibration.used_corners,
        camera.width,
        camera.height,
        COVERAGE_CELL_PX,
    );
    let cells = ((camera.width as f64 / COVERAGE_CELL_PX).ceil()
        * (camera.height as f64 / COVERAGE_CELL_PX).ceil()) as usize;
    let centre = vec![Vector2::new(w / 2.0, h / 2.0)];
    let edges = vec![
        Vector2::new(w / 2.0, 0.0),
        Vector2::new(w / 2.0, h),
        Vector2::new(0.0, h / 2.0),
        Vector2::new(w, h / 2.0),
    ];
    let corners = vec![
        Vector2::new(0.0, 0.0),
        Vector2::new(w, 0.0),
        Vector2::new(0.0, h),
        Vector2::new(w, h),
    ];
    let largest = |queries: &[Vector2<f64>]| -> Option<f64> {
        let (u, _) = projection_uncertainty(camera, covariance, &grid, queries)?;
        u.iter().map(|p| p.sigma_px).reduce(f64::max)
    };
    let (_, expected_rms_px) = projection_uncertainty(camera, covariance, &grid, &[])?;
    Some(UncertaintySummary {
        expected_rms_px,
        centre_px: largest(&centre)?,
        edges_px: largest(&edges)?,
        corners_px: largest(&corners).unwrap_or(f64::NAN),
        covered_fraction: grid.len() as f64 / cells as f64,
        grid,
    })
}
