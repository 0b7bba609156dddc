//! The stations of each bar clear of the other legs' bars, each with the other bar of its
//! parallelogram (its partner) beside it.

use nalgebra::Vector2;

use crate::fine::Partner;
use crate::predict::{BarPrediction, Station};

/// The other bar of a parallelogram beside a station, as the search placed it: on which side
/// of the station (0 beyond the first limb, 1 beyond the second), how far its centre line is
/// from the station's centre, and its searched half-width, px; or, `behind` the bar, as the
/// prediction placed it (a second look's).
#[derive(Clone, Copy, Debug)]
pub(super) struct Beside {
    pub(super) side: usize,
    pub(super) distance_px: f64,
    pub(super) half_width_px: f64,
    pub(super) behind: bool,
}

impl Beside {
    /// The partner's near limb with its searched half-width taken `ratio` times (a predicted
    /// one's as predicted: the limbs' own, not the gradient's peaks).
    pub(super) fn partner(&self, ratio: f64) -> Partner {
        let half_width_px = self.half_width_px * if self.behind { 1.0 } else { ratio };
        Partner {
            side: self.side,
            limb_px: self.distance_px - half_width_px,
            half_width_px,
            behind: self.behind,
        }
    }
}

/// A station of a bar clear of the other legs' bars.
#[derive(Clone, Copy, Debug)]
pub(super) struct ClearStation<'a> {
    /// The station's index on its bar (its place: every station of the bar counts).
    pub(super) k: usize,
    pub(super) station: &'a Station,
    /// The bar's partner beside it, if the partner was placed.
    pub(super) beside: Option<Beside>,
}

/// The point of the polyline of a bar's station centres nearest to `p` (px).
fn nearest_on_bar(p: &Vector2<f64>, stations: &[Station]) -> Vector2<f64> {
    stations
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0].centre, w[1].centre);
            let d = b - a;
            let t = ((p - a).dot(&d) / d.norm_squared().max(1e-12)).clamp(0.0, 1.0);
            a + d * t
        })
        .min_by(|a, b| (a - p).norm_squared().total_cmp(&(b - p).norm_squared()))
        .unwrap_or(Vector2::repeat(f64::INFINITY))
}

/// Distance from `p` to the polyline of a bar's station centres (px).
fn distance_to_bar(p: &Vector2<f64>, stations: &[Station]) -> f64 {
    (nearest_on_bar(p, stations) - p).norm()
}

/// The other bar of bar `b`'s parallelogram.
pub(super) fn partner_of(predicted: &[BarPrediction], b: usize) -> Option<usize> {
    (0..predicted.len()).find(|&o| o != b && predicted[o].leg == predicted[b].leg)
}

/// Each bar's bounding box of its station centres (lowest and highest coordinates, px).
pub(super) fn bounding_boxes(located: &[Vec<Station>]) -> Vec<[Vector2<f64>; 2]> {
    located
        .iter()
        .map(|stations| {
            stations.iter().fold(
                [
                    Vector2::repeat(f64::INFINITY),
                    Vector2::repeat(f64::NEG_INFINITY),
                ],
                |[low, high], s| [low.inf(&s.centre), high.sup(&s.centre)],
            )
        })
        .collect()
}

/// The stations of bar `b` clear of the other legs' bars (crossings are left out), each with
/// the other bar of its parallelogram beside it (the two often run a few px apart over the
/// whole bar), `behind` it where the other is placed as predicted behind it; `boxes` are the
/// bars' [`bounding_boxes`].
pub(super) fn clear_stations<'a>(
    b: usize,
    predicted: &[BarPrediction],
    located: &'a [Vec<Station>],
    boxes: &[[Vector2<f64>; 2]],
    behind: bool,
) -> Vec<ClearStation<'a>> {
    let partner = partner_of(predicted, b).filter(|&o| !located[o].is_empty());
    // A station farther from a bar's bounding box than the room it needs is farther from the
    // bar; the box is the cheap test, the polyline the exact one.
    let box_distance = |p: &Vector2<f64>, [low, high]: &[Vector2<f64>; 2]| {
        (low - p).sup(&(p - high)).sup(&Vector2::zeros()).norm()
    };
    located[b]
        .iter()
        .enumerate()
        .filter(|(_, s)| {
            located.iter().enumerate().all(|(o, other)| {
                if o == b || Some(o) == partner || other.is_empty() {
                    return true;
                }
                let room = s.half_width + other[other.len() / 2].half_width + 8.0;
                box_distance(&s.centre, &boxes[o]) > room
                    || distance_to_bar(&s.centre, other) > room
            })
        })
        .map(|(k, s)| ClearStation {
            k,
            station: s,
            beside: partner.map(|o| beside(s, &located[o], behind)),
        })
        .collect()
}

/// The partner, at stations `other`, beside station `s`.
fn beside(s: &Station, other: &[Station], behind: bool) -> Beside {
    let nearest = nearest_on_bar(&s.centre, other);
    let closest = other
        .iter()
        .min_by(|a, b| {
            (a.centre - s.centre)
                .norm_squared()
                .total_cmp(&(b.centre - s.centre).norm_squared())
        })
        .unwrap_or(&other[0]);
    Beside {
        side: usize::from((nearest - s.centre).dot(&s.normal) > 0.0),
        distance_px: (nearest - s.centre).norm(),
        half_width_px: closest.half_width,
        behind,
    }
}

/// Each bar's clear stations ([`clear_stations`]), none for a bar too short in the photo
/// (reported later without a profile); `hides[b]`: bar `b` is in front of its partner, placed
/// as predicted behind it.
pub(super) fn clear_stations_of_all<'a>(
    predicted: &[BarPrediction],
    located: &'a [Vec<Station>],
    hides: &[bool],
) -> Vec<Vec<ClearStation<'a>>> {
    let boxes = bounding_boxes(located);
    (0..located.len())
        .map(|b| {
            if located[b].len() < crate::MIN_STATIONS {
                Vec::new()
            } else {
                clear_stations(b, predicted, located, &boxes, hides[b])
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use legcal_model::Side;
    use nalgebra::Vector3;

    /// A bar crossed by another leg's bar keeps the stations away from the crossing (by the
    /// polyline's distance, the bounding boxes only a shortcut), and a far bar takes none.
    #[test]
    fn stations_near_another_legs_bar_are_not_clear() {
        let bar = |leg: usize, side: Side, from: (f64, f64), to: (f64, f64)| {
            let (from, to) = (Vector2::new(from.0, from.1), Vector2::new(to.0, to.1));
            let along = (to - from).normalize();
            BarPrediction {
                leg,
                side,
                top_in_cam: nalgebra::Point3::origin(),
                u_in_cam: Vector3::z(),
                stations: (0..=40)
                    .map(|k| Station {
                        s: k as f64,
                        centre: from + (to - from) * (k as f64 / 40.0),
                        normal: Vector2::new(-along.y, along.x),
                        half_width: 5.0,
                    })
                    .collect(),
            }
        };
        let predicted = vec![
            bar(0, Side::Plus, (100.0, 100.0), (500.0, 300.0)),
            bar(0, Side::Minus, (100.0, 130.0), (500.0, 330.0)),
            // Across the first bar at (300, 200), at an angle.
            bar(1, Side::Plus, (250.0, 50.0), (350.0, 350.0)),
            // Far from both.
            bar(2, Side::Plus, (700.0, 600.0), (900.0, 700.0)),
        ];
        let located: Vec<Vec<Station>> = predicted.iter().map(|p| p.stations.clone()).collect();
        let clear = clear_stations(0, &predicted, &located, &bounding_boxes(&located), false);
        let kept: Vec<usize> = clear.iter().map(|c| c.k).collect();
        let expected: Vec<usize> = (0..=40)
            .filter(|&k| {
                let centre = located[0][k].centre;
                [2, 3]
                    .iter()
                    .all(|&o| distance_to_bar(&centre, &located[o]) > 5.0 + 5.0 + 8.0)
            })
            .collect();
        assert_eq!(kept, expected);
        // The crossing takes the stations around the middle, and only those.
        assert!(!kept.contains(&20) && kept.contains(&0) && kept.contains(&40));
        assert!(kept.len() > 30 && kept.len() < 40, "{kept:?}");
        // Each with its partner beside it, on the side it lies.
        assert!(clear.iter().all(|c| c.beside.is_some_and(|b| b.side == 1)));
    }
}
