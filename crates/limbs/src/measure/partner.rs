//! The partner rounds: a bar whose partner changes its fits is fitted again with the partner
//! where the partner's own latest fits put it, until its limbs settle.

use nalgebra::Vector2;

use crate::fine::{limb_pair, partner_matters, LimbPair, Partner, Photo, StationFit};
use crate::predict::{BarPrediction, Station, STATION_SPACING_PX};

use super::clear::partner_of;
use super::held::HeldBar;

/// Most rounds of fitting a bar with its partner placed by the partner's own fits.
const PARTNER_ROUNDS: usize = 12;
/// The mean shift of a bar's limb points below which another round is not needed, px.
const PARTNER_SETTLED_PX: f64 = 0.005;

/// The mean distance between the limb points of two fits of a bar's stations (those of the
/// same station matched by their midpoints within a pixel), px; infinite with none in
/// common.
fn mean_limb_shift(before: &[LimbPair], after: &[LimbPair]) -> f64 {
    let middle = |p: &LimbPair| (p.points[0] + p.points[1]) / 2.0;
    let shifts: Vec<f64> = after
        .iter()
        .filter_map(|a| {
            before
                .iter()
                .find(|b| (middle(a) - middle(b)).norm() < 1.0)
                .map(|b| {
                    ((a.points[0] - b.points[0]).norm() + (a.points[1] - b.points[1]).norm()) / 2.0
                })
        })
        .collect();
    if shifts.is_empty() {
        return f64::INFINITY;
    }
    shifts.iter().sum::<f64>() / shifts.len() as f64
}

/// The partner beside station `s` where the partner's fitted limb points put it: each limb a
/// straight line through its four points nearest the station (within three stations), met
/// by the station's normal. `None` where the partner has no fits near or lies across the
/// station.
fn partner_from_fits(s: &Station, fits: &[LimbPair]) -> Option<Partner> {
    let cross = |a: Vector2<f64>, b: Vector2<f64>| a.x * b.y - a.y * b.x;
    let offsets: Vec<f64> = (0..2)
        .map(|k| {
            // Distance along the bar from the station.
            let along_bar = |p: &Vector2<f64>| cross(s.normal, p - s.centre).abs();
            let mut near: Vec<Vector2<f64>> = fits.iter().map(|p| p.points[k]).collect();
            near.sort_by(|a, b| along_bar(a).total_cmp(&along_bar(b)));
            near.truncate(4);
            if near.len() < 2 || along_bar(&near[0]) > 3.0 * STATION_SPACING_PX {
                return None;
            }
            let mean = near.iter().sum::<Vector2<f64>>() / near.len() as f64;
            let scatter = near
                .iter()
                .map(|p| (p - mean) * (p - mean).transpose())
                .sum::<nalgebra::Matrix2<f64>>();
            let eigen = scatter.symmetric_eigen();
            let along = eigen
                .eigenvectors
                .column(eigen.eigenvalues.imax())
                .into_owned();
            // s.centre + t n on the line mean + u along.
            let denominator = cross(s.normal, along);
            (denominator.abs() > 0.2).then(|| cross(mean - s.centre, along) / denominator)
        })
        .collect::<Option<Vec<f64>>>()?;
    let (near, far) = if offsets[0].abs() < offsets[1].abs() {
        (offsets[0], offsets[1])
    } else {
        (offsets[1], offsets[0])
    };
    (near * far > 0.0).then(|| Partner {
        side: usize::from(near > 0.0),
        limb_px: near.abs(),
        half_width_px: (far - near).abs() / 2.0,
        behind: false,
    })
}

/// Bar `b`'s limb pairs fitted again with its partner where the partner's latest fits put
/// it; `None` where the bar takes no part in this round: no held fits, a bar in front of
/// the other (`hides[b]`: it keeps the one behind where predicted), a partner with fewer
/// than three fits, or a partner that changes none of the bar's fits.
fn refit_beside_partner(
    photo: &Photo,
    predicted: &[BarPrediction],
    hides: &[bool],
    held: &[Result<HeldBar, String>],
    b: usize,
) -> Option<Vec<LimbPair>> {
    let o = partner_of(predicted, b)?;
    let Ok(bar) = &held[b] else {
        return None;
    };
    let partner_fits = held[o].as_ref().map_or(&[][..], |h| h.pairs.as_slice());
    if hides[b] || partner_fits.len() < 3 {
        return None;
    }
    let placed = |s: &Station, how: &StationFit| StationFit {
        partner: how
            .partner
            .and_then(|_| partner_from_fits(s, partner_fits))
            .or(how.partner),
        ..*how
    };
    // Whether the partner matters is looked at every 5th station: it changes slowly along
    // the bar, and placing the partner at every station costs profile fits.
    let matters = bar.pairs.iter().any(|p| p.with_partner)
        || bar.stations.iter().step_by(5).any(|h| {
            partner_matters(h.station, &h.how)
                || partner_matters(h.station, &placed(h.station, &h.how))
        });
    if !matters {
        return None;
    }
    Some(
        bar.stations
            .iter()
            .filter_map(|h| limb_pair(photo, h.station, &placed(h.station, &h.how)).ok())
            .collect(),
    )
}

/// The partner rounds over every bar's held fits. Where a bar's partner changes its fits
/// (fitted beside it, or the pixels ending halfway across the floor between), the partner was
/// placed as the search found it (its limbs where the gradient peaks, its width scaled by its
/// first pass's ratio): each round fits such a bar again with the partner's limbs where its
/// own latest fits put them (bar after bar, each from the latest fits of the bars before it),
/// until the limbs move less than `PARTNER_SETTLED_PX` on average (the floor between the two
/// and its grey level trade against each other, so each round moves the limbs only part of
/// the way). A bar takes part also where only the partner's fits show it that close: the
/// search may have placed the partner too far to matter, and then only the partner would be
/// fitted again, each leaving the other off.
pub(super) fn partner_rounds(
    photo: &Photo,
    predicted: &[BarPrediction],
    hides: &[bool],
    held: &mut [Result<HeldBar, String>],
) {
    for _ in 0..PARTNER_ROUNDS {
        let mut moved: f64 = 0.0;
        for b in 0..held.len() {
            let refitted = refit_beside_partner(photo, predicted, hides, held, b);
            if let (Some(refitted), Ok(bar)) = (refitted, &mut held[b]) {
                moved = moved.max(mean_limb_shift(&bar.pairs, &refitted));
                bar.pairs = refitted;
            }
        }
        if moved < PARTNER_SETTLED_PX {
            break;
        }
    }
}
