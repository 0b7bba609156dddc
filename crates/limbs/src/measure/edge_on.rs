//! The two bars of a leg one behind the other in the photo (the leg seen edge-on): which one
//! is in front, whether they overlap, and, from a refined prior, both placed where predicted.

use crate::fine::MIN_FLOOR_PX;
use crate::predict::{BarPrediction, Station};
use crate::MIN_STATIONS;

use super::clear::{bounding_boxes, clear_stations, partner_of, ClearStation};

/// Whether bar `b` is the one in front of the other of its parallelogram by the prior, at
/// the bar's middle (the two are parallel; seen edge-on, their depths differ by about their
/// spacing while their order across the image turns with the slightest error of the prior).
pub(super) fn in_front(predicted: &[BarPrediction], b: usize) -> bool {
    let (Some(o), Some(middle)) = (
        partner_of(predicted, b),
        predicted[b].stations.get(predicted[b].stations.len() / 2),
    ) else {
        return false;
    };
    let depth =
        |k: usize| (predicted[k].top_in_cam.coords + predicted[k].u_in_cam * middle.s).norm();
    depth(b) < depth(o)
}

/// At how many of a bar's stations in `clear` it and the other of its parallelogram overlap
/// in the photo (the partner's near limb inside the bar, or less than [`MIN_FLOOR_PX`] of
/// floor from it).
pub(super) fn overlapping_count(clear: &[ClearStation]) -> usize {
    clear
        .iter()
        .filter(|c| {
            c.beside
                .is_some_and(|b| b.partner(1.0).limb_px < c.station.half_width + MIN_FLOOR_PX)
        })
        .count()
}

/// Whether a bar and the other of its parallelogram overlap at more than half of the bar's
/// stations in `clear` (one behind the other, the leg seen edge-on).
pub(super) fn overlaps(clear: &[ClearStation]) -> bool {
    overlapping_count(clear) > clear.len() / 2
}

/// From a refined prior (a second look), each bar in front of the other of its leg, the two
/// overlapping in the photo over most of the bar, is placed where predicted in `located`, and
/// so is that other bar: the search cannot tell the two apart, and the prediction has them to
/// a fraction of a pixel. The bar in front is then fitted with the part of the other that
/// shows beside it. Returns, per bar, whether it is such a bar in front.
///
/// From a first look's prior neither is measured: fitted alone where the search put them,
/// the bar in front is measured on the strip the bar behind shows (the search swaps the two)
/// or on half a bar (it puts both on one).
pub(super) fn place_hidden_pairs(
    predicted: &[BarPrediction],
    located: &mut [Vec<Station>],
) -> Vec<bool> {
    let mut hides = vec![false; predicted.len()];
    let stations: Vec<Vec<Station>> = predicted.iter().map(|p| p.stations.clone()).collect();
    let boxes = bounding_boxes(&stations);
    for b in 0..predicted.len() {
        let Some(o) = partner_of(predicted, b) else {
            continue;
        };
        if stations[b].len() < MIN_STATIONS || !in_front(predicted, b) {
            continue;
        }
        if overlaps(&clear_stations(b, predicted, &stations, &boxes, false)) {
            hides[b] = true;
            located[b] = stations[b].clone();
            located[o] = stations[o].clone();
        }
    }
    hides
}
