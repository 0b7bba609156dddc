//! Cross-validation of the intrinsics, as mrcal does it: the views the calibration used are
//! split into two halves (alternate photos, in file order), each half is calibrated on its own,
//! and the two models are compared across the image (`legcal_lens::compare_models_at`).
//!
//! Two halves of the same kind of data disagree by their noise alone when the lens model fits:
//! each half's model has about twice the full calibration's covariance, so their difference
//! should be about `√(tr C_a + tr C_b)` at each pixel (`C` from
//! `legcal_lens::projection_uncertainty` with each half's own covariance). A difference well
//! above that says the model does not fit the data (distortion too simple, a bent board, a
//! detector bias), which more boards of the same kind would not cure.

use crate::{calibrate, BoardSpec, Calibration, CalibrationOptions, Detection};

/// Fewest used views of the full calibration for a cross-validation (three a half).
pub const MIN_VIEWS_CROSS_VALIDATION: usize = 6;

/// The two halves' calibrations.
#[derive(Clone, Debug)]
pub struct CrossValidation {
    /// Calibrated on the first, third, fifth … used view, and on the second, fourth ….
    pub halves: [Calibration; 2],
}

/// Calibrates each half of the views `calibration` used (`detections` in the order they were
/// given to it), with the same options; why not when too few views were used or a half does
/// not calibrate.
pub fn cross_validate(
    detections: &[Detection],
    calibration: &Calibration,
    board: &BoardSpec,
    options: &CalibrationOptions,
) -> Result<CrossValidation, String> {
    let used: Vec<Detection> = detections
        .iter()
        .zip(&calibration.views)
        .filter(|(_, view)| view.used)
        .map(|(detection, _)| detection.clone())
        .collect();
    if used.len() < MIN_VIEWS_CROSS_VALIDATION {
        return Err(format!(
            "{} views used; a cross-validation needs at least {MIN_VIEWS_CROSS_VALIDATION}",
            used.len()
        ));
    }
    let half = |parity: usize| -> Result<Calibration, String> {
        let views: Vec<Detection> = used
            .iter()
            .enumerate()
            .filter(|(i, _)| i % 2 == parity)
            .map(|(_, d)| d.clone())
            .collect();
        let count = views.len();
        calibrate(&views, board, options)
            .map_err(|e| format!("the half of {count} views does not calibrate: {e}"))
    };
    Ok(CrossValidation {
        halves: [half(0)?, half(1)?],
    })
}
