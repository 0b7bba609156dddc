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
///
/// The same from a refined prior for two bars side by side that the search put on one
/// another (overlapping where it placed them, apart where predicted; not two it swapped, which
/// do not overlap): a few px of floor
/// between them, where their limbs' gradients run into each other, and the search scores the
/// two together (on the Mitsuba set `dark-plastic`, 8 of 318 bars).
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
    // Two bars side by side that the search put on one another: their gradients run into
    // each other where the floor between them is a few px, and the search scores them together.
    // Every pair is decided on the search's places before any is moved.
    let searched = bounding_boxes(located);
    let merged: Vec<(usize, usize)> = (0..predicted.len())
        .filter_map(|b| Some((b, partner_of(predicted, b)?)))
        .filter(|&(b, o)| {
            !hides[b]
                && !hides[o]
                && stations[b].len() >= MIN_STATIONS
                && !located[b].is_empty()
                && overlaps(&clear_stations(b, predicted, located, &searched, false))
                && !overlaps(&clear_stations(b, predicted, &stations, &boxes, false))
        })
        .collect();
    for (b, o) in merged {
        located[b] = stations[b].clone();
        located[o] = stations[o].clone();
    }
    hides
}

#[cfg(test)]
mod tests {
    use super::*;
    use legcal_model::Side;
    use nalgebra::{Point3, Vector2, Vector3};

    /// A bar of leg `leg` from `from` to `to` (px), 41 stations of half-width 5 px, at the
    /// camera's distance `depth` (m).
    fn bar(leg: usize, side: Side, from: (f64, f64), to: (f64, f64), depth: f64) -> BarPrediction {
        let (from, to) = (Vector2::new(from.0, from.1), Vector2::new(to.0, to.1));
        let along = (to - from).normalize();
        BarPrediction {
            leg,
            side,
            top_in_cam: Point3::new(0.0, 0.0, depth),
            u_in_cam: Vector3::x(),
            stations: (0..=40)
                .map(|k| Station {
                    s: k as f64 * 0.01,
                    centre: from + (to - from) * (k as f64 / 40.0),
                    normal: Vector2::new(-along.y, along.x),
                    half_width: 5.0,
                })
                .collect(),
        }
    }

    /// Two bars of a leg 14 px apart (4 px of floor) side by side: where the search put both
    /// on one, a refined prior places them where predicted; where it found them apart, it
    /// leaves them.
    #[test]
    fn bars_side_by_side_the_search_merged_are_placed_where_predicted() {
        let predicted = vec![
            bar(0, Side::Plus, (100.0, 100.0), (500.0, 300.0), 1.0),
            bar(0, Side::Minus, (100.0, 114.0), (500.0, 314.0), 1.1),
            bar(1, Side::Plus, (700.0, 600.0), (900.0, 700.0), 1.0),
        ];
        let truth: Vec<Vec<Station>> = predicted.iter().map(|p| p.stations.clone()).collect();

        // Both on the first bar's place, 0.3 px apart.
        let mut merged = truth.clone();
        merged[1] = truth[0]
            .iter()
            .map(|s| Station {
                centre: s.centre + s.normal * 0.3,
                ..*s
            })
            .collect();
        let hides = place_hidden_pairs(&predicted, &mut merged);
        assert_eq!(hides, vec![false; 3]);
        for b in 0..3 {
            assert_eq!(merged[b], truth[b], "bar {b}");
        }

        // Found apart, 1 px off the prediction: kept as found.
        let found: Vec<Vec<Station>> = truth
            .iter()
            .map(|stations| {
                stations
                    .iter()
                    .map(|s| Station {
                        centre: s.centre + Vector2::new(1.0, 0.0),
                        ..*s
                    })
                    .collect()
            })
            .collect();
        let mut kept = found.clone();
        place_hidden_pairs(&predicted, &mut kept);
        assert_eq!(kept, found);
    }
}
