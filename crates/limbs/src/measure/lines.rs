//! The two limb lines of each bar, from its held fits' limb points.

use legcal_lens::Camera;
use legcal_model::Bar;
use nalgebra::{Vector2, Vector3};

use crate::fine::{fit_limb_line, LimbLine, LimbPair};
use crate::predict::BarPrediction;
use crate::MIN_STATIONS;

use super::held::HeldBar;

/// The limb lines of a bar with limb pairs `pairs` (at least [`MIN_STATIONS`]), both normals
/// oriented towards the bar: positive on the ray through the middle of its middle station.
/// `Err(Some(reason))` where the lines cannot be fitted, `Err(None)` (nothing reported) where
/// that middle point does not undistort.
fn bar_lines(camera: &Camera, pairs: &[LimbPair]) -> Result<[LimbLine; 2], Option<String>> {
    let edge = |k: usize| -> Vec<(Vector2<f64>, f64)> {
        pairs.iter().map(|p| (p.points[k], p.std_px[k])).collect()
    };
    let (Some(mut l0), Some(mut l1)) = (
        fit_limb_line(camera, &edge(0)),
        fit_limb_line(camera, &edge(1)),
    ) else {
        return Err(Some("limb lines could not be fitted".into()));
    };
    let middle = pairs[pairs.len() / 2];
    let Some(mid) = camera.undistort_normalized((middle.points[0] + middle.points[1]) / 2.0) else {
        return Err(None);
    };
    let ray = Vector3::new(mid.x, mid.y, 1.0);
    for line in [&mut l0, &mut l1] {
        if line.normal.dot(&ray) < 0.0 {
            line.normal = -line.normal;
        }
    }
    Ok([l0, l1])
}

/// Every bar's limb lines, in the prediction's order; a bar without them is `None`, and its
/// reason, if any, goes to `missing` (leg, side, reason). `clear_counts[b]`: how many of bar
/// `b`'s stations were clear of other legs. A bar needs `MIN_STATIONS·reduction` fitted
/// stations: [`MIN_STATIONS`] on the search's grid, the same length of bar at any resolution
/// (the stations are a fixed number of the photo's pixels apart, `reduction` times as many per
/// bar on a photo the search reduced `reduction` times).
pub(super) fn limb_lines(
    camera: &Camera,
    predicted: &[BarPrediction],
    held: Vec<Result<HeldBar, String>>,
    clear_counts: &[usize],
    reduction: usize,
    missing: &mut Vec<(Bar, String)>,
) -> Vec<Option<[LimbLine; 2]>> {
    let min_stations = MIN_STATIONS * reduction.max(1);
    held.into_iter()
        .enumerate()
        .map(|(b, bar)| {
            let reason = |text: String| (Bar::new(predicted[b].leg, predicted[b].side), text);
            let result = match bar {
                Err(text) => Err(Some(text)),
                Ok(HeldBar { pairs, .. }) if pairs.len() < min_stations => Err(Some(format!(
                    "only {} stations fitted (of {} clear)",
                    pairs.len(),
                    clear_counts[b]
                ))),
                Ok(HeldBar { pairs, .. }) => bar_lines(camera, &pairs),
            };
            match result {
                Ok(lines) => Some(lines),
                Err(text) => {
                    missing.extend(text.map(reason));
                    None
                }
            }
        })
        .collect()
}
