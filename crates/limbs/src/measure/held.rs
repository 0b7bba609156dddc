//! Each bar's held fits: its blur and light angle from the first pass, then every clear
//! station fitted for its limbs with those held.

use crate::fine::{limb_pair, LimbPair, Photo, StationFit};
use crate::predict::{BarPrediction, Station};
use crate::robust::{median, robust_line, Line};
use crate::MIN_STATIONS;

use super::clear::{partner_of, ClearStation};
use super::edge_on::{in_front, overlapping_count, overlaps};
use super::first::{width_ratio, FirstFit};

/// A clear station and how its held fit is made.
#[derive(Clone, Copy, Debug)]
pub(super) struct HeldStation<'a> {
    pub(super) station: &'a Station,
    pub(super) how: StationFit,
}

/// One bar's held fits.
#[derive(Clone, Debug)]
pub(super) struct HeldBar<'a> {
    /// Every clear station of the bar with how it is fitted.
    pub(super) stations: Vec<HeldStation<'a>>,
    /// The limb pairs of the stations that gave one, in station order.
    pub(super) pairs: Vec<LimbPair>,
}

/// What a bar's first pass gives its held fits, along the bar by the station's index `k`.
struct BarShape {
    /// The bar's blur (one value), px.
    sigma: f64,
    /// The light angle, rad: it turns along the bar with the viewing direction.
    theta: Line,
    /// The fitted centre's offset from the searched one along the station's normal, px.
    offset: Line,
    /// The fitted width over the searched one.
    ratio_along: Line,
    /// The median ratio of fitted to searched width: the held fits' windows (the search
    /// places the limbs where the gradient peaks, inside a shaded bar's silhouette).
    ratio: f64,
}

/// The held shape of a bar with first-pass fits `first` (three or more): the median blur,
/// and robust straight lines along the bar of the light angle, centre offset and width ratio.
fn bar_shape(first: &[FirstFit]) -> BarShape {
    let sigma = median(first.iter().map(|f| f.sigma).collect());
    // A station whose blur disagrees with the bar's is no clean profile (a joint, an
    // occluder, the photo's edge): its light angle is left out too, since one such at an end
    // of the bar tilts the angle's line.
    let spread = median(first.iter().map(|f| (f.sigma - sigma).abs()).collect()) * 1.4826;
    let limit = (3.0 * spread).max(0.15 * sigma);
    let angles: Vec<(f64, f64)> = first
        .iter()
        .filter(|f| (f.sigma - sigma).abs() <= limit)
        .map(|f| (f.k as f64, f.theta))
        .collect();
    let theta = robust_line(&angles);
    // Each held fit starts where the first pass's limbs run, not where the search put the
    // station (its limbs where the gradient peaks, its offsets on a 0.25-px grid), from which
    // a fit can end on something else.
    let along = |value: fn(&FirstFit) -> f64| {
        robust_line(
            &first
                .iter()
                .map(|f| (f.k as f64, value(f)))
                .collect::<Vec<_>>(),
        )
    };
    let (offset, ratio_along) = (along(|f| f.offset_px), along(|f| f.ratio));
    BarShape {
        sigma,
        theta,
        offset,
        ratio_along,
        ratio: width_ratio(first),
    }
}

/// Why bar `b`, with `stations` located and first-pass fits too few, has no profile; where
/// the search put the partner across the bar's limb, the two overlap in the photo (one
/// behind the other, the leg seen edge-on): it says so.
fn no_profile(
    predicted: &[BarPrediction],
    b: usize,
    stations: &[Station],
    clear: &[ClearStation],
) -> String {
    if overlaps(clear) {
        format!(
            "no bar profile found: it overlaps the other bar of its leg at {} \
             of its {} stations clear of other legs (one behind the other, the leg seen \
             edge-on: this bar {})",
            overlapping_count(clear),
            clear.len(),
            if in_front(predicted, b) {
                "in front"
            } else {
                "behind, one of its limbs hidden"
            }
        )
    } else {
        format!(
            "no bar profile found ({} of {} stations clear of other legs)",
            clear.len(),
            stations.len()
        )
    }
}

/// Every bar's held fits, or why it has none: at each clear station its limbs with the bar's
/// blur and light angle held, from where the first pass's limbs run, beside its partner as
/// the search placed it (the partner's width as its own first pass found it, else as this
/// bar's).
pub(super) fn held_fits<'a>(
    photo: &Photo,
    predicted: &[BarPrediction],
    located: &[Vec<Station>],
    clears: &[Vec<ClearStation<'a>>],
    firsts: &[Vec<FirstFit>],
) -> Vec<Result<HeldBar<'a>, String>> {
    located
        .iter()
        .enumerate()
        .map(|(b, stations)| {
            if stations.len() < MIN_STATIONS {
                return Err(format!(
                    "outside the photo or too short in it ({} stations predicted)",
                    stations.len()
                ));
            }
            let (clear, first) = (&clears[b], &firsts[b]);
            if first.len() < 3 {
                return Err(no_profile(predicted, b, stations, clear));
            }
            let shape = bar_shape(first);
            let partner_ratio = partner_of(predicted, b)
                .map(|o| &firsts[o])
                .filter(|f| f.len() >= 3)
                .map_or(shape.ratio, |f| width_ratio(f));
            let held: Vec<HeldStation> = clear
                .iter()
                .map(|c| {
                    let (k, s) = (c.k as f64, c.station);
                    let how = StationFit {
                        shape: Some((shape.sigma, shape.theta.at(k))),
                        width_start: shape.ratio,
                        start: Some((shape.offset.at(k), shape.ratio_along.at(k) * s.half_width)),
                        partner: c.beside.map(|b| b.partner(partner_ratio)),
                        ..StationFit::default()
                    };
                    HeldStation { station: s, how }
                })
                .collect();
            let pairs = held
                .iter()
                .filter_map(|h| limb_pair(photo, h.station, &h.how).ok())
                .collect();
            Ok(HeldBar {
                stations: held,
                pairs,
            })
        })
        .collect()
}
