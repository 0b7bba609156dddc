//! What the report's camera section draws, from the camera stage: the board views' RMS, the
//! corner residuals, the projection uncertainty across the image, and the cross-validation of
//! two half-calibrations (`legcal_camera::cross_validate`) mapped across the image.

use legcal_camera::CrossValidation;
use legcal_lens::{compare_models_at, projection_uncertainty, Camera, ModelComparison};
use legcal_report::camera::{CameraSection, CrossValidationView, HeatMap, ViewBar};
use nalgebra::Vector2;

use crate::CameraStage;

/// Side of the heat maps' cells, px: the cells that define the covered area.
pub const CELL_PX: f64 = legcal_camera::run::COVERAGE_CELL_PX;

/// The cross-validation's figures and its map.
#[derive(Clone, Debug)]
pub struct CrossValidationSummary {
    /// Views in each half.
    pub views: [usize; 2],
    /// The two models compared over the covered area.
    pub comparison: ModelComparison,
    /// The RMS difference the halves' own covariances predict over that area:
    /// `√(mean over the area of tr C_a + tr C_b)`, px.
    pub predicted_rms_px: f64,
    /// `|d(q)|` across the whole image, px.
    pub map: HeatMap,
}

/// The centres of the `CELL_PX` cells of the image, row by row: (columns, rows, centres).
pub fn image_grid(width: u32, height: u32) -> (usize, usize, Vec<Vector2<f64>>) {
    let columns = (width as f64 / CELL_PX).ceil() as usize;
    let rows = (height as f64 / CELL_PX).ceil() as usize;
    let centres = (0..rows * columns)
        .map(|i| {
            let (c, r) = ((i % columns) as f64, (i / columns) as f64);
            Vector2::new(
                ((c + 0.5) * CELL_PX).min(width as f64 - 1.0),
                ((r + 0.5) * CELL_PX).min(height as f64 - 1.0),
            )
        })
        .collect();
    (columns, rows, centres)
}

/// A heat map of `values` at the cells of `image_grid` (a value per cell that has one, by its
/// pixel; NaN elsewhere).
fn heat_map(camera: &Camera, values: &[(Vector2<f64>, f64)]) -> HeatMap {
    let (columns, rows, centres) = image_grid(camera.width, camera.height);
    let mut values_px = vec![f64::NAN; centres.len()];
    for (pixel, value) in values {
        if let Some(i) = centres.iter().position(|c| c == pixel) {
            values_px[i] = *value;
        }
    }
    HeatMap {
        columns,
        rows,
        cell_px: CELL_PX,
        values_px,
    }
}

/// The two halves compared over `fit_grid` (the area the boards covered) and across the image.
pub fn summarise_cross_validation(
    cv: &CrossValidation,
    fit_grid: &[Vector2<f64>],
) -> Result<CrossValidationSummary, String> {
    let [a, b] = &cv.halves;
    let (camera_a, camera_b) = (&a.intrinsics.camera, &b.intrinsics.camera);
    let (_, _, centres) = image_grid(camera_a.width, camera_a.height);
    let (comparison, differences) = compare_models_at(camera_a, camera_b, fit_grid, &centres)
        .ok_or("the two halves' models do not project the covered area")?;
    let expected_rms = |half: &legcal_camera::Calibration| -> Option<f64> {
        let covariance = half.intrinsics.covariance.as_ref()?;
        let (_, rms) = projection_uncertainty(&half.intrinsics.camera, covariance, fit_grid, &[])?;
        Some(rms)
    };
    let (Some(rms_a), Some(rms_b)) = (expected_rms(a), expected_rms(b)) else {
        return Err("a half's projection uncertainty cannot be computed".to_string());
    };
    let values: Vec<(Vector2<f64>, f64)> = differences
        .iter()
        .map(|d| (d.pixel, d.difference_px))
        .collect();
    let used = |half: &legcal_camera::Calibration| half.views.iter().filter(|v| v.used).count();
    Ok(CrossValidationSummary {
        views: [used(a), used(b)],
        comparison,
        predicted_rms_px: rms_a.hypot(rms_b),
        map: heat_map(camera_a, &values),
    })
}

/// The section's pictures for `stage`.
pub fn section(stage: &CameraStage) -> CameraSection {
    let camera = &stage.intrinsics.camera;
    let views = stage
        .file
        .views
        .iter()
        .map(|v| ViewBar {
            image: v.image.clone(),
            rms_px: if v.used { v.rms_px } else { None },
        })
        .collect();
    let residuals = stage
        .calibration
        .iter()
        .flat_map(|c| c.views.iter().filter(|v| v.used))
        .flat_map(|v| v.corners_px.iter().zip(&v.residuals_px))
        .map(|(c, r)| ([c.x, c.y], [r.x, r.y]))
        .collect();
    let (_, _, centres) = image_grid(camera.width, camera.height);
    // The rotation is fitted over the area the boards covered, or the whole image when the
    // camera was read from a file.
    let fit_grid = stage
        .calibration
        .as_ref()
        .map(|c| legcal_lens::covered_grid(&c.used_corners, camera.width, camera.height, CELL_PX))
        .filter(|g| g.len() >= 2)
        .unwrap_or_else(|| centres.clone());
    let uncertainty = stage.intrinsics.covariance.as_ref().and_then(|covariance| {
        let (per_pixel, _) = projection_uncertainty(camera, covariance, &fit_grid, &centres)?;
        let values: Vec<(Vector2<f64>, f64)> =
            per_pixel.iter().map(|u| (u.pixel, u.sigma_px)).collect();
        Some(heat_map(camera, &values))
    });
    CameraSection {
        width: camera.width,
        height: camera.height,
        views,
        residuals,
        uncertainty,
        uncertainty_centre_corner_px: stage
            .file
            .projection_uncertainty
            .as_ref()
            .map(|u| (u.centre_px, u.corners_px)),
        cross_validation: stage
            .cross_validation
            .as_ref()
            .map_err(Clone::clone)
            .map(|cv| CrossValidationView {
                views: cv.views,
                map: cv.map.clone(),
                rms_px: cv.comparison.rms_px,
                predicted_rms_px: cv.predicted_rms_px,
            }),
    }
}
